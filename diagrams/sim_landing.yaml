# The default scenario of `vioquad sim` and `make demo`: the whole stack of the thesis.
# SimVehicle with the down camera, the forward stereo pair and the IMU; GtsamVio estimates the
# state from stereo + IMU (no ground truth is fed back); the vehicle takes off after the VIO
# has initialised at rest, flies the lawnmower search, detects the AprilTag pad, plans the
# FOV-constrained min-snap landing (certified method), regenerates it on the way down, tracks
# it with PAMPC and disarms at touchdown. A key not given here keeps its default
# (docs/SCENARIO_REFERENCE.md).
name: sim_landing
description: search and land on VIO with the FOV-constrained planner and PAMPC (the thesis's stack)
duration: 90.0
controller: {kind: pampc}
estimator: {kind: vio}
mission: {kind: search_and_land}
# The IMU shakes with the rotors as a real one does (sensors.imu.vibration; docs/DECISIONS.md).
sensors:
  imu: {vibration: {enabled: true}}
