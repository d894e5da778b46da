# The thesis's hardware experiment (5.1, 5.6): search, find the AprilTag pad with the 160 deg
# down camera, land on it with FOV-constrained planning and PAMPC, on stereo-inertial VIO that
# also goes to PX4 as external vision (docs/HARDWARE.md for the PX4 parameters).
#   vioquad fly diagrams/hardware_landing.yaml --mavlink /dev/ttyTHS0,921600
# It needs components other issues add: estimator vio (GtsamVio), controller pampc, mission
# search_and_land (LandingSupervisor) and the pad estimator; until they are in the build it
# loads but `vioquad fly` stops with "... is not available in this build".
name: hardware_landing
description: search and land on the AprilTag pad on VIO, over MAVLink to PX4 (Jetson + D435i)
duration: 120.0
vehicle:
  kind: mavlink
  mavlink:
    url: udpin:127.0.0.1:14540
    thrust_map: [0.0, 0.05, -0.0015, 0.00004]   # tools/fit_thrust_map.py
    low_battery_v: 14.0
    fcu_origin: [0.0, 0.0, 0.0]   # EKF2 fuses our VIO (EKF2_EV_CTRL): PX4's frame is W
    cameras:
      # IMX219-160 on the Jetson's CSI port (needs OpenCV built with GStreamer).
      down_source: "nvarguscamerasrc ! video/x-raw(memory:NVMM),width=1280,height=720,framerate=30/1 ! nvvidconv ! video/x-raw,format=BGRx ! videoconvert ! video/x-raw,format=BGR ! appsink drop=1 max-buffers=1"
      down_camchain: calibration/camchain-down.yaml
      realsense: true               # D435i: IR stereo pair + IMU (pip install pyrealsense2)
      stereo_camchain: calibration/camchain-d435i.yaml
controller:
  kind: pampc
estimator:
  kind: vio
mission:
  kind: search_and_land
sensors:
  # The VIO integrates the IMU by what its samples are: the D435i's are its sensor's readings
  # at their stamps, not means over a period (sensors.imu.sampling).
  imu: {sampling: point}
