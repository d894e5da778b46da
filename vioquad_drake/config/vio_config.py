"""The `estimator.vio` section: GtsamVio's front end, smoother, consistency test and
initialisation (estimation/vio/)."""

import dataclasses

from vioquad_drake.config.loader import field


@dataclasses.dataclass
class VioInitConfig:
    """How the VIO initialises (core/rest_test.py, estimation/vio/motion_init.py). At rest: the
    IMU's 0.1 s block means still over `duration_s` (rotor vibration averages out) and no image
    motion; the mean rate is then the gyro bias, however large. In motion, where the data never
    rests: gravity, velocity and the gyro bias from the first stereo keyframes' relative poses
    and the IMU preintegrated between them."""
    duration_s: float = field(0.5, min=0.05, max=10.0, doc="rest window before the first keyframe, s")
    block_s: float = field(0.1, min=0.005, max=1.0, doc="the IMU averaged over blocks this long "
                           "(longer than a vibration period, shorter than a motion), s")
    max_accel_block_std: float = field(0.15, min=0.0, doc="spread of the accelerometer's block "
                                       "means at rest, m/s^2 (EuRoC V1_01 on its stand, rotors "
                                       "running: <= 0.11)")
    max_gyro_block_std: float = field(0.01, min=0.0, doc="spread of the gyro's block means at "
                                      "rest, rad/s (V1_01: <= 0.0073; its flight: 0.02-0.15)")
    max_gravity_error: float = field(0.15, min=0.0, doc="| |mean specific force| - g | at rest, "
                                     "m/s^2")
    max_image_motion_px: float = field(1.0, min=0.0, doc="median track displacement over the "
                                       "window at rest, px (tells a steady rotation or velocity "
                                       "from rest, which the IMU cannot)")
    max_gyro_mean_imu_only: float = field(0.2, min=0.0, doc="run IMU-only (no camera to ask): "
                                          "|mean rate| at rest, a bound on the gyro bias, rad/s")
    in_motion: bool = field(True, doc="initialise in motion when no rest is found")
    motion_keyframes: int = field(6, min=3, max=50, doc="keyframes the in-motion initialisation "
                                  "solves over")
    motion_min_span_s: float = field(1.0, min=0.1, max=10.0, doc="least time those keyframes "
                                     "span, s")


@dataclasses.dataclass
class VioConfig:
    max_features: int = field(200, min=10, max=2000, doc="corners tracked at most")
    grid: list[int] = field(default_factory=lambda: [8, 6], length=2,
                            doc="buckets for new corners: cells across, down")
    min_distance_px: float = field(12.0, min=1.0, doc="least distance between corners, px")
    keyframe_parallax_px: float = field(12.0, min=0.0, doc="parallax that makes a keyframe, px")
    keyframe_max_interval_s: float = field(0.3, min=0.01, doc="a keyframe at least this often, s")
    smoother_lag_s: float = field(2.0, min=0.1, max=60.0, doc="fixed-lag smoother's window, s")
    pixel_sigma: float = field(1.0, min=0.01, doc="stereo factors' pixel noise, px")
    ransac_threshold_px: float = field(1.0, min=0.1, doc="2-point RANSAC inlier threshold, px")
    init: VioInitConfig = field(default_factory=VioInitConfig,
                                doc="initialisation: at rest, or in motion where the data never rests")
    imu_noise_scale: float = field(1.0, min=0.1, max=100.0,
                                   doc="inflates the IMU noise densities the smoother assumes")
    consistency_check: bool = field(True, doc="test vision against the IMU each keyframe: detects "
                                    "bias jumps and divergence (estimation/vio/consistency.py)")
    bias_adaptation: bool = field(True, doc="on a detected bias jump, loosen the bias random walk "
                                  "for 2 s so the smoother absorbs it (false: detect only)")

    REPLACED_KEYS = {"init_duration_s": "now 'estimator.vio.init.duration_s'"}
