# SITL over real MAVLink bytes in lockstep: tools/fake_px4.py flies the Drake SimVehicle and
# sends the ground truth as HIL_STATE_QUATERNION; the fly diagram follows its clock and renders
# the down camera from that truth in a render-only copy of the world.
#   vioquad fly diagrams/sitl_landing.yaml --spawn-peer
# (or run `python tools/fake_px4.py diagrams/sitl_landing.yaml --lockstep` yourself first).
# The thesis's mission (search, AprilTag pad estimate, FOV-constrained plans, PAMPC) on PX4's
# own estimate (estimator fcu). On VIO, as hardware_landing.yaml flies it:
#   --set estimator.kind=vio --set sensors.stereo.enabled=true
name: sitl_landing
description: lockstep SITL over MAVLink - search and land on the AprilTag pad (PX4's estimate)
duration: 90.0
vehicle:
  kind: mavlink
  mavlink:
    url: udpin:127.0.0.1:14540
    sitl: true
    lockstep: true
controller:
  kind: pampc
estimator:
  kind: fcu
mission:
  kind: search_and_land
sensors:
  stereo: {enabled: false}
