"""Estimation: what the vehicle knows of itself and of the pad, from its sensors only:
`estimation.vio` (GtsamVio, stereo-inertial odometry) and `estimation.pad` (LandingPadEstimator,
the AprilTag pad). The two are independent of each other.
"""
