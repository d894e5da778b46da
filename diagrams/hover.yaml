# Take off to 1.5 m, hover, land in place and disarm: the first flight of any vehicle.
name: hover
description: take off to 1.5 m, hover 5 s, land in place, disarm (ground-truth state)
duration: 25.0
controller:
  kind: geometric
estimator:
  kind: ground_truth
sensors:
  down_camera_enabled: false
  stereo: {enabled: false}
  imu: {enabled: false}
mission:
  kind: scripted
  takeoff_height: 1.5
  hover_time: 5.0
  land_on: here
