"""Filters of the pad's world pose X_WA over detections (pure, no Context).

- `ExponentialPadFilter`: the thesis's smoothing s = a x + (1 - a) s, a = 0.01 per frame at
  30 Hz, made rate-aware: over a gap dt the weight is a_eff = 1 - (1 - a)^(dt * rate), as if the
  measurement had held for the whole gap, so dropped frames do not slow the smoother down. The
  gap counted is capped at `max_gap` so a long occlusion does not make one detection replace
  the average. Rotation: the same weight along the geodesic (slerp). Covariance: the same
  average of the measurement covariances (errors of successive frames are nearly the same
  error, not independent, so the average does not shrink it).
- `KalmanPadFilter`: constant velocity for a moving pad. Position and velocity in W with white
  acceleration noise `accel_std`; the orientation as a random walk (`rotation_std` rad/sqrt(s))
  in a separate 3-state error filter. Measurements: the position and rotation blocks of the
  PnP covariance carried to W.
- `NoFilter`: the newest measurement.

Covariances are over [dtheta_W (3), dp_W (3)] (pad_pose.py's convention).
"""

from __future__ import annotations

import abc
import copy
import math

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

from vioquad_drake.core.rotations import nearest_rotation, rot_exp, rot_log

FILTERS = ("exponential", "kalman", "none")
SMOOTHING_REFERENCE_HZ = 30.0     # the rate at which smoothing_alpha is given (the thesis's)


class PadFilter(abc.ABC):
    """Common interface: `update(t, X_WA, covariance) -> bool` (False: not used), `estimate()`
    -> (X_WA, v_W, covariance, t), `initialised`."""

    def __init__(self):
        self.t = -math.inf
        self.R = np.eye(3)
        self.p = np.zeros(3)
        self.v = np.zeros(3)
        self.cov = np.eye(6)
        self.initialised = False

    def __deepcopy__(self, memo):
        # Drake deep-copies its state twice per update: a shallow copy with fresh arrays is
        # enough (RigidTransforms are never changed in place) and a tenth of the cost.
        twin = copy.copy(self)
        for key, value in vars(self).items():
            if isinstance(value, np.ndarray):
                setattr(twin, key, value.copy())
        return twin

    def _initialise(self, t, X_WA: RigidTransform, cov):
        self.t = float(t)
        self.R = X_WA.rotation().matrix().copy()
        self.p = X_WA.translation().copy()
        self.cov = np.array(cov, dtype=float)
        self.initialised = True

    @abc.abstractmethod
    def update(self, t: float, X_WA: RigidTransform, cov) -> bool:
        """Fold in a measurement captured at t; False if it is older than the estimate."""

    def estimate(self):
        X = RigidTransform(RotationMatrix(nearest_rotation(self.R)), self.p.copy())
        return X, self.v.copy(), self.cov.copy(), self.t


class NoFilter(PadFilter):
    def update(self, t, X_WA, cov) -> bool:
        if self.initialised and t < self.t:
            return False
        self._initialise(t, X_WA, cov)
        return True


class ExponentialPadFilter(PadFilter):
    def __init__(self, alpha: float = 0.01, rate_hz: float = SMOOTHING_REFERENCE_HZ,
                 max_gap: float = 0.5):
        super().__init__()
        if not 0.0 < alpha <= 1.0:
            raise ValueError(f"key 'pad_estimator.smoothing_alpha': expected in (0, 1], "
                             f"got {alpha}")
        self.alpha, self.rate_hz, self.max_gap = float(alpha), float(rate_hz), float(max_gap)

    def weight(self, dt: float) -> float:
        frames = min(max(dt, 0.0), self.max_gap) * self.rate_hz
        return 1.0 - (1.0 - self.alpha) ** frames

    def update(self, t, X_WA, cov) -> bool:
        if not self.initialised:
            self._initialise(t, X_WA, cov)
            return True
        if t < self.t:
            return False
        a = self.weight(t - self.t)
        self.p = a * X_WA.translation() + (1.0 - a) * self.p
        R_x = X_WA.rotation().matrix()
        self.R = rot_exp(a * rot_log(R_x @ self.R.T)) @ self.R
        self.cov = a * np.asarray(cov, dtype=float) + (1.0 - a) * self.cov
        self.t = float(t)
        return True


class KalmanPadFilter(PadFilter):
    def __init__(self, accel_std: float = 0.5, rotation_std: float = 0.05,
                 initial_speed_std: float = 1.0):
        super().__init__()
        self.accel_std = float(accel_std)
        self.rotation_std = float(rotation_std)
        self.initial_speed_std = float(initial_speed_std)
        self.P = np.eye(6)          # [p, v]
        self.P_rot = np.eye(3)

    def _initialise(self, t, X_WA, cov):
        super()._initialise(t, X_WA, cov)
        self.v = np.zeros(3)
        cov = np.asarray(cov, dtype=float)
        self.P = np.zeros((6, 6))
        self.P[:3, :3] = cov[3:, 3:]
        self.P[3:, 3:] = self.initial_speed_std**2 * np.eye(3)
        self.P_rot = cov[:3, :3].copy()

    def predict(self, t: float):
        """The state and covariances moved to time t (>= the filter's time)."""
        dt = float(t) - self.t
        F = np.eye(6)
        F[:3, 3:] = dt * np.eye(3)
        q = self.accel_std**2
        Q = np.zeros((6, 6))
        Q[:3, :3] = q * dt**4 / 4.0 * np.eye(3)
        Q[:3, 3:] = Q[3:, :3] = q * dt**3 / 2.0 * np.eye(3)
        Q[3:, 3:] = q * dt**2 * np.eye(3)
        self.p = self.p + dt * self.v
        self.P = F @ self.P @ F.T + Q
        self.P_rot = self.P_rot + self.rotation_std**2 * dt * np.eye(3)
        self.t = float(t)
        self._sync_cov()

    def update(self, t, X_WA, cov) -> bool:
        if not self.initialised:
            self._initialise(t, X_WA, cov)
            self._sync_cov()
            return True
        if t < self.t:
            return False
        self.predict(t)
        cov = np.asarray(cov, dtype=float)
        # Position: z = H x + noise, H = [I 0]; Joseph form keeps P symmetric positive.
        H = np.hstack([np.eye(3), np.zeros((3, 3))])
        S = H @ self.P @ H.T + cov[3:, 3:]
        K = self.P @ H.T @ np.linalg.inv(S)
        x = np.concatenate([self.p, self.v]) + K @ (X_WA.translation() - self.p)
        A = np.eye(6) - K @ H
        self.P = A @ self.P @ A.T + K @ cov[3:, 3:] @ K.T
        self.p, self.v = x[:3], x[3:]
        # Orientation: error state in W.
        S_r = self.P_rot + cov[:3, :3]
        K_r = self.P_rot @ np.linalg.inv(S_r)
        self.R = rot_exp(K_r @ rot_log(X_WA.rotation().matrix() @ self.R.T)) @ self.R
        A_r = np.eye(3) - K_r
        self.P_rot = A_r @ self.P_rot @ A_r.T + K_r @ cov[:3, :3] @ K_r.T
        self._sync_cov()
        return True

    def _sync_cov(self):
        self.cov = np.zeros((6, 6))
        self.cov[:3, :3] = self.P_rot
        self.cov[3:, 3:] = self.P[:3, :3]

    @property
    def velocity_covariance(self) -> np.ndarray:
        return self.P[3:, 3:].copy()


def make_filter(config) -> PadFilter:
    """The filter of `scenario.pad_estimator`."""
    if config.filter == "exponential":
        return ExponentialPadFilter(config.smoothing_alpha, SMOOTHING_REFERENCE_HZ,
                                    config.smoothing_max_gap)
    if config.filter == "kalman":
        return KalmanPadFilter(config.kalman_accel_std, config.kalman_rotation_std)
    if config.filter == "none":
        return NoFilter()
    raise ValueError(f"key 'pad_estimator.filter': unknown {config.filter!r} "
                     f"(expected one of {FILTERS})")
