"""Stereo-inertial odometry. `GtsamVio` (the LeafSystem: ports `imu`, `imu_time`, the stereo
images and their capture times in; `state_estimate`, `vio_status` out) over `VioEstimator`,
which the offline runner (`offline_runner.run_dataset`, `vioquad vio`) shares: the OpenCV front
end (`stereo_front_end.StereoFrontEnd`), the GTSAM fixed-lag smoother back end
(`vio_backend.VioBackend`), EuRoC ASL datasets (`euroc_dataset.EurocDataset`) and trajectory
errors in the TUM format (`trajectory_metrics`: ATE, RPE, Umeyama alignment).
"""
