"""The landing pad from the down camera. `LandingPadEstimator` (the LeafSystem: `down_image`,
`down_image_time`, `state_estimate` in; `pad_estimate`, `pad_relative`, `pad_pixel` out) over
the per-frame `pad_tracker.PadTracker`: AprilTag detection and gates (`tag_detection`), the joint
pose fit of all tags with its covariance (`pad_pose`), and the filters of the world pose
(`pad_filter`: exponential smoothing, constant-velocity Kalman).
"""
