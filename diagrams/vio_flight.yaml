# The VIO tests' flight (tests/conftest.py renders it once per session): rest on the ground
# 1 s (VIO initialises at rest), take off, the waypoint search of sim_landing.yaml, all on
# GtsamVio's estimate, with the stereo pair and the IMU only (no down camera: not needed).
name: vio_flight
description: take off from rest and fly the waypoint search on VIO (stereo + IMU)
duration: 30.0
controller:
  kind: geometric
estimator:
  kind: vio
# The IMU shakes with the rotors as a real one does (sensors.imu.vibration; docs/DECISIONS.md).
sensors:
  down_camera_enabled: false
  imu: {vibration: {enabled: true}}
mission:
  kind: scripted
  takeoff_delay: 1.0
  takeoff_height: 1.5
  hover_time: 1.0
  cruise_speed: 1.0
  waypoints:
    - [0.0, 0.0, 1.5]
    - [4.0, 0.0, 1.5]
    - [4.0, 2.0, 1.5]
    - [0.0, 2.0, 1.5]
    - [0.0, 4.0, 1.5]
    - [3.0, 4.0, 1.5]
  land_on: pad
