"""The rest test both estimators initialise on (GtsamVio's VioEstimator and the
FallbackEstimator): the newest `duration_s` of samples still.

On a vehicle whose rotors are spinning the IMU is not quiet at rest: rotor vibration gives a
per-sample spread of 0.2-1.3 m/s^2 and 0.01-0.1 rad/s (EuRoC V1_01 on its stand before take-off),
while a real MEMS gyro's bias can be 0.08 rad/s and more. So the test does not bound the
per-sample spread or the mean rate. It averages the samples over blocks of `block_s` (0.1 s:
vibration at tens of hertz and above, aliased or not, averages out; motion does not) and asks:
- the block means of the accelerometer do not move (a rotation about a horizontal axis turns
  gravity in the body: 0.15 rad/s over 0.5 s moves it by 0.7 m/s^2),
- the block means of the gyro do not move (an accelerating rotation),
- |mean specific force| is g (no linear acceleration along it),
- and the camera sees no motion: the median track displacement over the window is under
  `max_image_motion_px`. Only the image tells a constant rotation about the vertical, or a
  constant velocity, from rest; with it, the mean rate is taken as the gyro bias whatever its
  size. At 1 px over 0.5 s with fx ~ 460 px a rotation above 0.005 rad/s is seen, so that bounds
  the bias error the test lets through.
Without a camera (the fallback, or the VIO run IMU-only) nothing can tell a constant yaw rate
from a gyro bias: then |mean rate| must stay under `max_gyro_mean_imu_only`, a bound on the
bias, not on motion.

Measured on EuRoC V1_01 (ADIS16448 at 200 Hz, rotors running on the stand 1.5-4.8 s): block
std of the accelerometer 0.013-0.106 m/s^2, of the gyro 0.0009-0.0073 rad/s, | |a| - g |
<= 0.046 m/s^2 over 0.5 s windows; in the flight after it the gyro's block std is 0.02-0.15
rad/s and | |a| - g | up to 0.8 m/s^2, while the accelerometer's block std can be as low as at
rest (smooth flight reads a steady thrust): the gyro's blocks and the image decide there.
"""

import dataclasses

import numpy as np

from vioquad_drake.core.port_types import GRAVITY


@dataclasses.dataclass(frozen=True)
class RestTest:
    duration_s: float = 0.5
    block_s: float = 0.1                   # averaging block, s
    max_accel_block_std: float = 0.15      # spread of the accelerometer's block means, m/s^2
    max_gyro_block_std: float = 0.01       # spread of the gyro's block means, rad/s
    max_gravity_error: float = 0.15        # | |mean a| - g |, m/s^2
    max_image_motion_px: float = 1.0       # median track displacement over the window, px
    max_gyro_mean_imu_only: float = 0.2    # |mean rate| without a camera, rad/s


@dataclasses.dataclass(frozen=True)
class RestStats:
    accel_mean: np.ndarray                 # (3,)
    gyro_mean: np.ndarray                  # (3,)
    accel_block_std: np.ndarray            # (3,) std of the block means per axis
    gyro_block_std: np.ndarray             # (3,)
    blocks: int


def block_stats(accel, gyro, rate_hz: float, rest: RestTest) -> RestStats:
    """The window's statistics: whole blocks of `block_s` from its newest sample back."""
    accel, gyro = np.asarray(accel, float), np.asarray(gyro, float)
    per_block = max(1, int(round(rest.block_s * rate_hz)))
    k = len(accel) // per_block
    if k == 0:
        return RestStats(accel.mean(axis=0), gyro.mean(axis=0), np.full(3, np.inf),
                         np.full(3, np.inf), 0)
    n = k * per_block
    a_blocks = accel[-n:].reshape(k, per_block, 3).mean(axis=1)
    g_blocks = gyro[-n:].reshape(k, per_block, 3).mean(axis=1)
    return RestStats(a_blocks.mean(axis=0), g_blocks.mean(axis=0), a_blocks.std(axis=0),
                     g_blocks.std(axis=0), k)


def still(stats: RestStats, rest: RestTest, image_motion_px: float | None = None) -> bool:
    """The statistics pass the rest test; `image_motion_px` None: no camera to ask."""
    if stats.blocks < 2:
        return False
    imu_still = bool(np.max(stats.accel_block_std) <= rest.max_accel_block_std
                     and np.max(stats.gyro_block_std) <= rest.max_gyro_block_std
                     and abs(np.linalg.norm(stats.accel_mean) - GRAVITY) <= rest.max_gravity_error)
    if not imu_still:
        return False
    if image_motion_px is None:
        return bool(np.linalg.norm(stats.gyro_mean) <= rest.max_gyro_mean_imu_only)
    return bool(image_motion_px <= rest.max_image_motion_px)


@dataclasses.dataclass
class BlockMoments:
    """Running sums for `still` over a block of samples with a fixed-size state (the
    FallbackEstimator's memory): the open averaging block, and the first two moments of the
    closed blocks' means."""
    per_block: int = 20
    n_open: int = 0
    open_sum: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(6))
    blocks: int = 0
    means_sum: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(6))
    means_sq: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(6))

    def add(self, accel, gyro):
        self.n_open += 1
        self.open_sum = self.open_sum + np.concatenate([accel, gyro])
        if self.n_open == self.per_block:
            mean = self.open_sum / self.n_open
            self.blocks += 1
            self.means_sum = self.means_sum + mean
            self.means_sq = self.means_sq + mean * mean
            self.n_open, self.open_sum = 0, np.zeros(6)

    @property
    def samples(self) -> int:
        return self.blocks * self.per_block + self.n_open

    def stats(self) -> RestStats:
        if self.blocks == 0:
            return RestStats(np.zeros(3), np.zeros(3), np.full(3, np.inf), np.full(3, np.inf), 0)
        mean = self.means_sum / self.blocks
        std = np.sqrt(np.maximum(self.means_sq / self.blocks - mean * mean, 0.0))
        return RestStats(mean[:3], mean[3:], std[:3], std[3:], self.blocks)
