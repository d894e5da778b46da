"""Vision-IMU consistency of GtsamVio: bias jumps detected and absorbed, divergence detected.

The test. At each keyframe the front end measures the camera's motion since the previous
keyframe from vision alone (PnP RANSAC on the tracks with their stereo depth at that
keyframe) with its covariance C_v (from the inliers' reprojection residuals and the PnP
Jacobian, `pnp_covariance`), and the estimator predicts the same motion from the IMU
preintegrated with the current bias estimate. Their difference is the *motion innovation* d
(rotation dtheta, rad, and translation dp, m, in the IMU frame). With the bias right it is
noise; a gyro bias off by db adds db * dt to dtheta each keyframe, an accelerometer bias off
by da adds about da * dt^2 / 2 (plus the velocity error it builds) to dp. Over the newest m
keyframes,

    chi2_m = (sum d)^T (sum (C_v + C_0))^-1 (sum d)          (6 dof)

with C_0 = diag(sigma_R^2, sigma_p^2) the prediction's own error (the IMU's noise over a
keyframe, the linearisation and the covariance's own approximations: 1.5 mrad, 1.5 cm). A bias
step adds up coherently (the sums grow like m), noise like sqrt(m), and chi2 = max over
m = 2 .. `window_keyframes` (the onset is unknown: a large step shows in two keyframes,
0.015 rad/s in about five). Weighting by the
PnP's own covariance is what keeps blurred, noisy or dropped frames from looking like a
fault: they widen C_v, not the test.

Vision has errors this model does not know (tracks that drift, depth from a noisy disparity,
the rotation-translation ambiguity of a narrow view): measured at rest on the ground with
1.6 px of blur and 1.5 grey levels of noise (and through the climb after), chi2 sat at 17-37
for seconds with the estimate within 5 cm of the truth, while the diverging runs (no adaptation)
stayed above 48 from 0.6 s after the step. So a jump needs the 0.999 quantile and divergence
twice it, held for 1 s.

chi2 above the chi-square(6) quantile `chi2_threshold` is a *jump*: the response is to loosen
the bias random walk of the IMU factors (the newest ones already in the smoother and the next
ones, for `adapt_s`), so that the smoother moves the bias to the new value within a few
keyframes instead of bending the trajectory (a bias random walk of 2e-5 rad/s^2/sqrt(Hz) lets
the gyro bias move 1e-5 rad/s per keyframe: a 0.03 rad/s step would take hours). A false jump
costs little (a looser bias for 2 s), so this test is sensitive.

Divergence (the health signal) is specific: the estimate is declared diverged when chi2
stays above `divergence_chi2` for `diverged_after_s` (with adaptation the window restarts at
the jump, so this counts from the first window made with the loosened bias: measured, chi2
falls from about 50 to 1-3 at the next keyframe when the bias moves), or when
the smoother's own position sigma grows beyond `max_position_sigma_m`. A keyframe where PnP
finds no consensus is no evidence either way (blur and noise do that, not only divergence).
A keyframe whose consensus PnP found only at its retry threshold (3 px, for noisy tracks) may
set off a jump but never start a divergence: its covariance, from the inliers' residuals,
underrates the error of the stereo points it rests on (measured: in a fault campaign a
take-off under 1.9 px of blur and 2 grey levels of noise held chi2 at 40-94 with the
estimate 7 mm from the truth and was declared diverged; with this rule it flew on). So
divergence needs the statistic above the threshold both over the whole window and over its
strict keyframes, on a strict keyframe; a loose one can end a divergence spell (chi2 back
under), not begin one.
The rule can only delay or drop an alarm of the rule without it, never add one.
Once diverged it stays so (the supervisor flies on the fallback; re-trusting an estimate
that went wrong is a decision for a reset, not for the next good keyframe).
"""

from __future__ import annotations

import collections
import dataclasses

import cv2
import numpy as np

from vioquad_drake.core.rotations import rot_log


@dataclasses.dataclass(frozen=True)
class ConsistencyParams:
    enabled: bool = True                 # run the test (False: never flags, never adapts)
    adapt: bool = True                   # loosen the bias walk on a jump (False: detect only)
    window_keyframes: int = 6
    rotation_sigma_rad: float = 1.5e-3   # the prediction's error per keyframe (C_0)
    translation_sigma_m: float = 0.015
    chi2_threshold: float = 22.46        # chi-square(6) at 0.999
    adapt_s: float = 2.0                 # loosened bias walk this long after a jump
    adapt_gyro_walk: float = 0.01        # rad/s/sqrt(s): a 0.03 rad/s step in a few keyframes
    adapt_accel_walk: float = 0.1        # m/s^2/sqrt(s): a 0.15 m/s^2 step likewise
    diverged_after_s: float = 1.0        # grossly inconsistent this long (after any jump)
    divergence_chi2: float = 44.9        # "grossly": twice the jump threshold (see above)
    max_position_sigma_m: float = 0.3

    @classmethod
    def from_config(cls, vio_config) -> "ConsistencyParams":
        return cls(enabled=vio_config.consistency_check, adapt=vio_config.bias_adaptation)


def pnp_covariance(points, uv, rvec, tvec, K) -> np.ndarray:
    """Covariance (6x6, [rvec, tvec]) of a PnP pose from its inliers: sigma^2 (J^T J)^-1,
    J the reprojection Jacobian and sigma^2 the residuals' variance (2n - 6 dof)."""
    points = np.asarray(points, float).reshape(-1, 3)
    projected, jacobian = cv2.projectPoints(points, rvec, tvec, K, None)
    r = (projected.reshape(-1, 2) - np.asarray(uv, float).reshape(-1, 2)).ravel()
    J = jacobian[:, 0:6]
    dof = max(len(r) - 6, 1)
    sigma2 = max(float(r @ r) / dof, 1e-4)       # never below 0.01 px: exact data is not exact
    return sigma2 * np.linalg.pinv(J.T @ J)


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


def innovation_covariance(vision_covariance, T_IL, p: ConsistencyParams) -> np.ndarray:
    """C_v + C_0 in the IMU frame (6x6, [rotation, translation]). PnP's [rvec, tvec] blocks
    are rotated into the IMU frame; the kf-to-current inversion and the lever arm couple them
    by |t| sigma_R (millimetres over a keyframe), which C_0 covers."""
    R = np.asarray(T_IL, float)[:3, :3]
    A = np.zeros((6, 6))
    A[0:3, 0:3] = A[3:6, 3:6] = R
    C = np.zeros((6, 6)) if vision_covariance is None else A @ vision_covariance @ A.T
    return C + np.diag([p.rotation_sigma_rad ** 2] * 3 + [p.translation_sigma_m ** 2] * 3)


def window_chi2(innovations, covariances) -> float:
    """The statistic of the module docstring over the given innovations (6,) and their
    covariances (6x6), the largest over the newest m = 2 .. n."""
    n = len(innovations)
    if n == 0:
        return 0.0
    best = 0.0
    for m in range(min(2, n), n + 1):
        s = np.sum(innovations[-m:], axis=0)
        S = np.sum(covariances[-m:], axis=0)
        best = max(best, float(s @ np.linalg.solve(S, s)))
    return best


class ConsistencyMonitor:
    """Call `keyframe(t, innovation, covariance, position_sigma)` once per keyframe
    (innovation (6,) [dtheta, dp] and its covariance, or None when vision gave no motion);
    read `adapting(t)`, `healthy`, `reason`, `jumps`, `chi2`."""

    def __init__(self, params: ConsistencyParams = ConsistencyParams()):
        self.p = params
        self._window = collections.deque(maxlen=max(2, params.window_keyframes))
        self._strict = collections.deque(maxlen=max(2, params.window_keyframes))  # divergence
        self.chi2 = 0.0
        self.jumps = 0
        self._last_jump = -np.inf
        self.adapt_until = -np.inf
        self.inconsistent_since = None
        self.healthy = True
        self.reason = ""

    def adapting(self, t: float) -> bool:
        return self.p.enabled and self.p.adapt and t < self.adapt_until

    def keyframe(self, t: float, innovation, covariance, position_sigma=None,
                 strict: bool = True) -> bool:
        """Update with one keyframe; returns True when a bias jump is detected now. `strict`:
        vision's motion had consensus at PnP's own threshold, not only at the retry's (the
        module docstring: such a keyframe may set off a jump, not start a divergence)."""
        p = self.p
        if not p.enabled:
            return False
        jump = False
        if innovation is not None:
            entry = (np.asarray(innovation, float), np.asarray(covariance, float))
            self._window.append(entry)
            self.chi2 = window_chi2([d for d, _ in self._window], [c for _, c in self._window])
            if strict:
                self._strict.append(entry)
            grossly = self.chi2 > p.divergence_chi2
            if strict and grossly and window_chi2([d for d, _ in self._strict],
                                                  [c for _, c in self._strict]) > p.divergence_chi2:
                if self.inconsistent_since is None:
                    self.inconsistent_since = t
            elif strict or not grossly:
                self.inconsistent_since = None
            if (self.chi2 > p.chi2_threshold and not self.adapting(t)
                    and t - self._last_jump > p.adapt_s):
                jump = True
                self.jumps += 1
                self._last_jump = t
                if p.adapt:
                    self.adapt_until = t + p.adapt_s
                    # the innovations so far were made with the old bias: start afresh
                    self._window.clear()
                    self._strict.clear()
                    self.inconsistent_since = None
        if self.healthy:
            self._check_divergence(t, position_sigma)
        return jump

    def _check_divergence(self, t, position_sigma):
        p = self.p
        since = self.inconsistent_since
        if since is not None and t - since >= p.diverged_after_s:
            self._diverged(f"vision and IMU disagree since t={since:.2f} s (chi2 "
                              f"{self.chi2:.0f})")
        elif position_sigma is not None and position_sigma > p.max_position_sigma_m:
            self._diverged(f"position sigma {position_sigma:.2f} m")

    def _diverged(self, reason):
        self.healthy = False
        self.reason = reason
