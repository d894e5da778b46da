# The default pad's layout without tag 3 (one of the four large tags): a layout with no
# rotational symmetry, so a landing must turn to the pad's own heading (up to pi) instead of
# the nearest of four. For measurement-level campaigns (sensors.model: measurement) of yaw
# changes near pi; the texture (pad.png) still shows tag 3, which a rendered run's detector
# would see and the estimator ignore (its id is not in this layout).
family: tag36h11
pad_size: 1.0
frame: 'A: origin at the pad''s top-surface centre, z up (out of the pad), x along
  the pad''s yaw'
size_means: edge of the black square (8x8 cells incl. the black border), m
corner_order: 'OpenCV ArUco: top-left, top-right, bottom-right, bottom-left of the
  marker as printed, viewed from above (yaw 0: marker top towards +y_A); pupil_apriltags
  corner k = corners[[1, 0, 3, 2][k]]'
mesh: pad.obj
texture: pad.png
pdf: pad.pdf
tags:
- id: 0
  size: 0.34
  position: [0.2875, 0.2875, 0.0]
  yaw: 0.0
  corners:
  - [0.1175, 0.4575, 0.0]
  - [0.4575, 0.4575, 0.0]
  - [0.4575, 0.1175, 0.0]
  - [0.1175, 0.1175, 0.0]
- id: 1
  size: 0.34
  position: [-0.2875, 0.2875, 0.0]
  yaw: 0.0
  corners:
  - [-0.4575, 0.4575, 0.0]
  - [-0.1175, 0.4575, 0.0]
  - [-0.1175, 0.1175, 0.0]
  - [-0.4575, 0.1175, 0.0]
- id: 2
  size: 0.34
  position: [-0.2875, -0.2875, 0.0]
  yaw: 0.0
  corners:
  - [-0.4575, -0.1175, 0.0]
  - [-0.1175, -0.1175, 0.0]
  - [-0.1175, -0.4575, 0.0]
  - [-0.4575, -0.4575, 0.0]
- id: 4
  size: 0.12
  position: [0.0, 0.165, 0.0]
  yaw: 0.0
  corners:
  - [-0.06, 0.225, 0.0]
  - [0.06, 0.225, 0.0]
  - [0.06, 0.105, 0.0]
  - [-0.06, 0.105, 0.0]
- id: 5
  size: 0.12
  position: [-0.165, 0.0, 0.0]
  yaw: 0.0
  corners:
  - [-0.225, 0.06, 0.0]
  - [-0.105, 0.06, 0.0]
  - [-0.105, -0.06, 0.0]
  - [-0.225, -0.06, 0.0]
- id: 6
  size: 0.12
  position: [0.0, -0.165, 0.0]
  yaw: 0.0
  corners:
  - [-0.06, -0.105, 0.0]
  - [0.06, -0.105, 0.0]
  - [0.06, -0.225, 0.0]
  - [-0.06, -0.225, 0.0]
- id: 7
  size: 0.12
  position: [0.165, 0.0, 0.0]
  yaw: 0.0
  corners:
  - [0.105, 0.06, 0.0]
  - [0.225, 0.06, 0.0]
  - [0.225, -0.06, 0.0]
  - [0.105, -0.06, 0.0]
- id: 8
  size: 0.12
  position: [0.0, 0.355, 0.0]
  yaw: 0.0
  corners:
  - [-0.06, 0.415, 0.0]
  - [0.06, 0.415, 0.0]
  - [0.06, 0.295, 0.0]
  - [-0.06, 0.295, 0.0]
- id: 9
  size: 0.12
  position: [-0.355, 0.0, 0.0]
  yaw: 0.0
  corners:
  - [-0.415, 0.06, 0.0]
  - [-0.295, 0.06, 0.0]
  - [-0.295, -0.06, 0.0]
  - [-0.415, -0.06, 0.0]
- id: 10
  size: 0.12
  position: [0.0, -0.355, 0.0]
  yaw: 0.0
  corners:
  - [-0.06, -0.295, 0.0]
  - [0.06, -0.295, 0.0]
  - [0.06, -0.415, 0.0]
  - [-0.06, -0.415, 0.0]
- id: 11
  size: 0.12
  position: [0.355, 0.0, 0.0]
  yaw: 0.0
  corners:
  - [0.295, 0.06, 0.0]
  - [0.415, 0.06, 0.0]
  - [0.415, -0.06, 0.0]
  - [0.295, -0.06, 0.0]
- id: 12
  size: 0.05
  position: [0.04375, 0.04375, 0.0]
  yaw: 0.0
  corners:
  - [0.01875, 0.06875, 0.0]
  - [0.06875, 0.06875, 0.0]
  - [0.06875, 0.01875, 0.0]
  - [0.01875, 0.01875, 0.0]
- id: 13
  size: 0.05
  position: [-0.04375, 0.04375, 0.0]
  yaw: 0.0
  corners:
  - [-0.06875, 0.06875, 0.0]
  - [-0.01875, 0.06875, 0.0]
  - [-0.01875, 0.01875, 0.0]
  - [-0.06875, 0.01875, 0.0]
- id: 14
  size: 0.05
  position: [-0.04375, -0.04375, 0.0]
  yaw: 0.0
  corners:
  - [-0.06875, -0.01875, 0.0]
  - [-0.01875, -0.01875, 0.0]
  - [-0.01875, -0.06875, 0.0]
  - [-0.06875, -0.06875, 0.0]
- id: 15
  size: 0.05
  position: [0.04375, -0.04375, 0.0]
  yaw: 0.0
  corners:
  - [0.01875, -0.01875, 0.0]
  - [0.06875, -0.01875, 0.0]
  - [0.06875, -0.06875, 0.0]
  - [0.01875, -0.06875, 0.0]
- id: 16
  size: 0.02
  position: [0.0, 0.0, 0.0]
  yaw: 0.0
  corners:
  - [-0.01, 0.01, 0.0]
  - [0.01, 0.01, 0.0]
  - [0.01, -0.01, 0.0]
  - [-0.01, -0.01, 0.0]
