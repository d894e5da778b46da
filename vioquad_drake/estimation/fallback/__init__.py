"""The fallback estimator: attitude and height from the raw IMU, barometer and rangefinder
only, independent of the VIO, for the state-source switch to fall back on when the VIO fails.
`FallbackEstimator` (the LeafSystem: `imu`, optional `barometer` and `rangefinder` in;
`attitude`, `vertical`, `fallback_status` out) over the pure maths of `mahony` (Mahony's
explicit complementary filter with gyro-bias correction) and `vertical_filter` (a linear Kalman
filter of height, vertical speed, baro bias and vertical accelerometer bias).
"""
