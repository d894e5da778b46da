# The default scenario of `vioquad sim` and `make demo`.
# Until the mission issue lands this is the foundation's version: take off, fly a waypoint
# path over the search area, and land on the pad at its known (scenario) pose, on
# ground-truth state with the geometric controller.
name: sim_landing
description: take off, waypoint path, land on the known pad (ground-truth state)
duration: 60.0
controller:
  kind: geometric
estimator:
  kind: ground_truth
mission:
  kind: scripted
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
