"""The IMU rest test both estimators initialise on (GtsamVio's VioEstimator and the
FallbackEstimator): the newest `duration_s` of samples still. A quadrotor's accelerometer reads
about [0, 0, tau] in smooth flight too, so the bounds are tight (about 4 sigma of EuRoC-like
noise at 200 Hz) and the gyro's mean counts (what a gyro bias can be)."""

import dataclasses

import numpy as np

from vioquad_drake.core.port_types import GRAVITY


@dataclasses.dataclass(frozen=True)
class RestTest:
    duration_s: float = 0.5
    max_accel_std: float = 0.1           # m/s^2 per axis
    max_gyro_std: float = 0.01           # rad/s per axis
    max_gyro_mean: float = 0.05          # |mean rate|, rad/s
    max_gravity_error: float = 0.15      # | |mean a| - g |, m/s^2


def still(accel_mean, accel_std, gyro_mean, gyro_std, rest: RestTest) -> bool:
    """The samples' statistics (per axis) pass the rest test."""
    return bool(np.max(accel_std) <= rest.max_accel_std and np.max(gyro_std) <= rest.max_gyro_std
                and np.linalg.norm(gyro_mean) <= rest.max_gyro_mean
                and abs(np.linalg.norm(accel_mean) - GRAVITY) <= rest.max_gravity_error)
