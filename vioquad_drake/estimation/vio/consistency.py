"""Vision-IMU consistency of GtsamVio: bias jumps detected and absorbed, divergence detected.

The test. At each keyframe the front end measures the camera's motion since the previous
keyframe from vision alone (PnP RANSAC on the tracks with their stereo depth at that
keyframe), and the estimator predicts the same motion from the IMU preintegrated with the
current bias estimate. Their difference is the *motion innovation* (rotation dtheta, rad, and
translation dp, m, in the IMU frame). With the bias right it is vision noise only; a gyro bias
off by db adds db * dt to dtheta each keyframe, an accelerometer bias off by da adds about
da * dt^2 / 2 (plus the velocity error it builds) to dp. Over the newest m keyframes, with the
per-keyframe noise sigmas measured on the simulator (measurement-level tracks: about 1.7, 1.0
and 0.6 mrad on the camera axes; 5-15 mm):

    chi2_m = |sum dtheta|^2 / (m sigma_R^2) + |sum dp|^2 / (m sigma_p^2)     (6 dof)

and chi2 = max over m = 2 .. `window_keyframes` (the onset is unknown: a large step shows
in two keyframes, 0.015 rad/s in about five).

A bias step adds up coherently (the sums grow like n), noise like sqrt(n). chi2 above the
chi-square quantile `chi2_threshold` is a *jump*: the response is to loosen the bias random
walk of the IMU factors (the newest ones already in the smoother and the next ones, for
`adapt_s`), so that the smoother moves the bias to the new value within a few keyframes
instead of bending the trajectory (a bias random walk of 2e-5 rad/s^2/sqrt(Hz) lets the gyro
bias move 1e-5 rad/s per keyframe: a 0.03 rad/s step would take hours). A false jump costs
little (a looser bias for 2 s), so this test is sensitive.

Divergence (the health signal) is specific: the estimate is declared diverged when the
innovation stays inconsistent longer than `diverged_after_s` (with adaptation: the bias had
its chance and did not absorb it), when vision finds no consensus with the prediction
(PnP fails or keeps under `min_inlier_fraction` of the tracks) for `lost_keyframes` keyframes
in a row, or when the smoother's own position sigma grows beyond `max_position_sigma_m`.
Once diverged it stays so (the supervisor flies on the fallback; re-trusting an estimate
that went wrong is a decision for a reset, not for the next good keyframe).
"""

from __future__ import annotations

import collections
import dataclasses

import numpy as np

from vioquad_drake.core.rotations import rot_log


@dataclasses.dataclass(frozen=True)
class ConsistencyParams:
    enabled: bool = True                 # run the test (False: never flags, never adapts)
    adapt: bool = True                   # loosen the bias walk on a jump (False: detect only)
    window_keyframes: int = 6
    rotation_sigma_rad: float = 2.0e-3   # vision-vs-IMU rotation innovation per keyframe
    translation_sigma_m: float = 0.015   # and translation
    chi2_threshold: float = 22.46        # chi-square(6) at 0.999
    adapt_s: float = 2.0                 # loosened bias walk this long after a jump
    adapt_gyro_walk: float = 0.01        # rad/s/sqrt(s): a 0.03 rad/s step in a few keyframes
    adapt_accel_walk: float = 0.1        # m/s^2/sqrt(s): a 0.15 m/s^2 step likewise
    diverged_after_s: float = 1.0        # inconsistent this long past any adaptation: diverged
    min_inlier_fraction: float = 0.3
    lost_keyframes: int = 4
    max_position_sigma_m: float = 0.3

    @classmethod
    def from_config(cls, vio_config) -> "ConsistencyParams":
        return cls(enabled=vio_config.consistency_check, adapt=vio_config.bias_adaptation)


def motion_innovation(T_kf_cur_predicted, T_cur_kf_vision_L, T_IL):
    """(dtheta_I, dp_I): vision's motion of the camera since the keyframe against the IMU's
    prediction. `T_kf_cur_predicted`: the IMU frame's pose at the current frame in the
    keyframe's IMU frame (4x4); `T_cur_kf_vision_L`: PnP's keyframe-camera pose in the
    current camera frame (4x4); `T_IL`: the left camera in the IMU frame."""
    T_IL = np.asarray(T_IL, float)
    T_LI = np.linalg.inv(T_IL)
    T_pred_L = T_LI @ np.asarray(T_kf_cur_predicted, float) @ T_IL      # L_kf -> L_cur
    T_vis_L = np.linalg.inv(np.asarray(T_cur_kf_vision_L, float))
    # the vision motion seen from the predicted one, in the current camera frame
    E = np.linalg.inv(T_pred_L) @ T_vis_L
    R_IL = T_IL[:3, :3]
    return R_IL @ rot_log(E[:3, :3]), R_IL @ E[:3, 3]


def window_chi2(dthetas, dps, p: ConsistencyParams) -> float:
    """The 6-dof statistic of the module docstring, the largest over the newest m = 2 ..
    n innovations given (a step of unknown onset: the window that starts at it sums the
    most; a large step shows in two keyframes, a small one in more)."""
    best = 0.0
    for m in range(min(2, len(dthetas)), len(dthetas) + 1):
        if m == 0:
            continue
        r = np.sum(dthetas[-m:], axis=0)
        t = np.sum(dps[-m:], axis=0)
        best = max(best, float(r @ r / (m * p.rotation_sigma_rad ** 2)
                               + t @ t / (m * p.translation_sigma_m ** 2)))
    return best


class ConsistencyMonitor:
    """Call `keyframe(t, innovation, inlier_fraction, position_sigma)` once per keyframe
    (innovation (dtheta, dp) or None when vision gave no motion); read `adapting(t)`,
    `healthy`, `reason`, `jumps`, `chi2`."""

    def __init__(self, params: ConsistencyParams = ConsistencyParams()):
        self.p = params
        self._window = collections.deque(maxlen=max(1, params.window_keyframes))
        self.chi2 = 0.0
        self.jumps = 0
        self.jump_times: list[float] = []
        self.adapt_until = -np.inf
        self.inconsistent_since = None
        self.lost_in_a_row = 0
        self.healthy = True
        self.reason = ""
        self.t_diverged = None

    def adapting(self, t: float) -> bool:
        return self.p.enabled and self.p.adapt and t < self.adapt_until

    def keyframe(self, t: float, innovation, inlier_fraction: float | None,
                 position_sigma: float | None = None) -> bool:
        """Update with one keyframe; returns True when a bias jump is detected now."""
        p = self.p
        if not p.enabled:
            return False
        jump = False
        if innovation is None and inlier_fraction is None:
            return False              # vision did not try (too few tracks): no evidence
        if innovation is None or (inlier_fraction is not None
                                  and inlier_fraction < p.min_inlier_fraction):
            self.lost_in_a_row += 1
        else:
            self.lost_in_a_row = 0
            self._window.append(innovation)
            self.chi2 = window_chi2([d for d, _ in self._window], [q for _, q in self._window], p)
            if self.chi2 > p.chi2_threshold:
                if self.inconsistent_since is None:
                    self.inconsistent_since = t
                if not self.adapting(t) and (not self.jump_times
                                             or t - self.jump_times[-1] > p.adapt_s):
                    jump = True
                    self.jumps += 1
                    self.jump_times.append(t)
                    if p.adapt:
                        self.adapt_until = t + p.adapt_s
                        # the innovations so far were made with the old bias: start afresh
                        self._window.clear()
            else:
                self.inconsistent_since = None
        if self.healthy:
            self._check_divergence(t, position_sigma)
        return jump

    def _check_divergence(self, t, position_sigma):
        p = self.p
        grace = p.adapt_s if p.adapt else 0.0
        since = self.inconsistent_since
        if since is not None and t - since > p.diverged_after_s + (
                grace if self.jump_times and since <= self.jump_times[-1] + grace else 0.0):
            self._diverged(t, f"vision and IMU disagree since t={since:.2f} s (chi2 "
                              f"{self.chi2:.0f})")
        elif self.lost_in_a_row >= p.lost_keyframes:
            self._diverged(t, f"no vision consensus with the prediction for "
                              f"{self.lost_in_a_row} keyframes")
        elif position_sigma is not None and position_sigma > p.max_position_sigma_m:
            self._diverged(t, f"position sigma {position_sigma:.2f} m")

    def _diverged(self, t, reason):
        self.healthy = False
        self.reason = reason
        self.t_diverged = float(t)
