# The thesis's own FOV constraints (4.15)-(4.16) at the knots with its linear theta schedule,
# for the comparison with the certified method of the default.
name: sim_landing_thesis_fov
description: search and land on VIO with the thesis's FOV constraints (4.15)-(4.16)
duration: 90.0
controller: {kind: pampc}
estimator: {kind: vio}
planner: {fov_method: thesis}
mission: {kind: search_and_land}
# The IMU shakes with the rotors as a real one does (sensors.imu.vibration; docs/DECISIONS.md).
sensors:
  imu: {vibration: {enabled: true}}
