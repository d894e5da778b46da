# SITL over real MAVLink bytes in lockstep: tools/fake_px4.py flies the Drake SimVehicle and
# sends the ground truth as HIL_STATE_QUATERNION; the fly diagram follows its clock.
#   vioquad fly diagrams/sitl_landing.yaml --spawn-peer
# (or run `python tools/fake_px4.py diagrams/sitl_landing.yaml --lockstep` yourself first).
# Until the mission (issue 8), VIO and PAMPC issues land this flies the scripted mission on
# PX4's estimate with the geometric controller to the pad's known pose; then switch to
# estimator vio, controller pampc and mission search_and_land as in hardware_landing.yaml.
name: sitl_landing
description: lockstep SITL over MAVLink - take off, fly to the pad, land on it (fcu estimate)
duration: 40.0
vehicle:
  kind: mavlink
  initial_position: [2.0, 2.0]
  mavlink:
    url: udpin:127.0.0.1:14540
    sitl: true
    lockstep: true
controller:
  kind: geometric
estimator:
  kind: fcu
mission:
  kind: scripted
  takeoff_height: 1.5
  hover_time: 1.0
  cruise_speed: 1.0
  land_on: pad
