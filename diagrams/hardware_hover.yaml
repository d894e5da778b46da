# The first flight anyone makes on a real vehicle (docs/HARDWARE.md): take off to 1 m, hover
# 5 s, land in place and disarm, on PX4's own estimate (estimator fcu), no cameras.
#   vioquad fly diagrams/hardware_hover.yaml --mavlink /dev/ttyTHS0,921600
# Against the PX4-semantics peer on this machine:
#   vioquad fly diagrams/hardware_hover.yaml --spawn-peer
name: hardware_hover
description: take off to 1 m, hover 5 s, land in place, disarm (PX4's estimate, over MAVLink)
duration: 30.0
vehicle:
  kind: mavlink
  mavlink:
    url: udpin:127.0.0.1:14540     # PX4 (or mavlink-router) sending to the offboard API port
    # Fit yours with tools/fit_thrust_map.py from a flight log before flying.
    thrust_map: [0.0, 0.05, -0.0015, 0.00004]
    low_battery_v: 14.0            # 4S: LAND below 3.5 V per cell
controller:
  kind: geometric
estimator:
  kind: fcu
sensors:
  down_camera_enabled: false
  stereo: {enabled: false}
  imu: {enabled: false}
mission:
  kind: scripted
  takeoff_height: 1.0
  takeoff_speed: 0.5
  hover_time: 5.0
  land_on: here
