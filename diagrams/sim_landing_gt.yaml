# The search-and-land mission on ground-truth state instead of VIO (stereo off: nothing uses it).
name: sim_landing_gt
description: search and land with PAMPC and the FOV-constrained planner, on ground-truth state
duration: 90.0
controller: {kind: pampc}
estimator: {kind: ground_truth}
mission: {kind: search_and_land}
# The IMU shakes with the rotors as a real one does (sensors.imu.vibration; docs/DECISIONS.md).
sensors:
  stereo: {enabled: false}
  imu: {vibration: {enabled: true}}
