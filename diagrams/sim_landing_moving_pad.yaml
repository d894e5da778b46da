# The pad rides a platform moving back and forth at 0.3 m/s along x inside the search area:
# the platform's motion, the pad estimator's constant-velocity Kalman filter, the planner's
# end velocity (the pad's), PAMPC's predicted pad, the supervisor following it down, and the
# vehicle landing on and riding the platform.
name: sim_landing_moving_pad
description: search and land on a pad moving at 0.3 m/s, on VIO
duration: 90.0
controller: {kind: pampc}
estimator: {kind: vio}
mission: {kind: search_and_land}
pad:
  position: [2.5, 3.0, 0.0]
  motion: {kind: line, speed: 0.3, extent: 1.0, heading: 0.0}
pad_estimator: {filter: kalman}
# The IMU shakes with the rotors as a real one does (sensors.imu.vibration; docs/DECISIONS.md).
sensors:
  imu: {vibration: {enabled: true}}
