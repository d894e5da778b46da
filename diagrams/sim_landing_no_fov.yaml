# The thesis's comparison: the same mission without FOV constraints in the planner and without
# the perception term in the MPC (plain MPC tracking an unconstrained min-snap landing).
name: sim_landing_no_fov
description: search and land on VIO, no FOV constraints, perception weight 0
duration: 90.0
controller:
  kind: pampc
  pampc: {w_perception: 0.0}
estimator: {kind: vio}
planner: {fov: false}
mission: {kind: search_and_land}
# The IMU shakes with the rotors as a real one does (sensors.imu.vibration; docs/DECISIONS.md).
sensors:
  imu: {vibration: {enabled: true}}
