"""The back end of GtsamVio (GTSAM): keyframe states X (Pose3 of the IMU frame I in W),
V (velocity in W) and B (IMU bias), linked by CombinedImuFactors (preintegration with the
bias random walk inside), one SmartStereoProjectionPoseFactor per landmark (the landmark is
eliminated: only poses are variables), optimised by an IncrementalFixedLagSmoother whose
lag bounds the window. Pure: no Drake, no OpenCV.

Smart factors and marginalisation: a landmark's factor is replaced (removed and re-added
with the new observation) each keyframe that sees it. When the oldest pose it touches leaves
the window, iSAM2 folds the factor into the marginal on the remaining poses and deletes it;
later observations of that landmark then start a fresh factor (no measurement counted twice).

Bias jumps (vio/consistency.py): `add_keyframe(..., bias_walk=...)` gives the new IMU factor a
looser bias random walk, and with `loosen_recent` the newest IMU factors already in the
smoother are replaced by loosened copies (a factor's noise cannot be widened in place), so the
bias can step at the keyframe where the jump happened.

Degeneracy: an indeterminant system (GTSAM throws), a non-finite or implausible estimate,
resets the smoother at the IMU-predicted state with wider priors, flagged by `resets`.
"""

from __future__ import annotations

import collections
import dataclasses

import gtsam
import gtsam_unstable
import numpy as np
from gtsam.symbol_shorthand import B, V, X

from vioquad_drake.core.port_types import GRAVITY


@dataclasses.dataclass(frozen=True)
class BackendParams:
    smoother_lag_s: float = 2.0
    pixel_sigma: float = 1.0
    gyro_noise_density: float = 1.7e-4      # rad/s/sqrt(Hz)
    accel_noise_density: float = 2.0e-3     # m/s^2/sqrt(Hz)
    gyro_random_walk: float = 1.9e-5        # rad/s^2/sqrt(Hz)
    accel_random_walk: float = 3.0e-3       # m/s^3/sqrt(Hz)
    imu_noise_scale: float = 1.0            # inflates the densities (unmodelled effects)
    integration_sigma: float = 1e-4
    landmark_distance_threshold_m: float = 40.0
    outlier_rejection_px: float = 3.0       # a smart factor's triangulation error beyond: none
    relinearize_threshold: float = 0.01
    extra_iterations: int = 1
    # priors at the start (at rest: attitude from gravity, yaw and position known)
    prior_tilt_sigma: float = 0.01           # rad
    prior_yaw_sigma: float = 1e-3           # rad
    prior_position_sigma: float = 1e-3      # m
    prior_velocity_sigma: float = 0.01      # m/s
    prior_accel_bias_sigma: float = 0.05    # m/s^2
    prior_gyro_bias_sigma: float = 2e-3     # rad/s
    # plausibility (beyond these the estimate is taken as diverged)
    max_speed: float = 30.0
    max_accel_bias: float = 1.0
    max_gyro_bias: float = 0.3
    max_jump_m: float = 1.0                 # from the IMU prediction, per keyframe
    min_landmarks: int = 8                  # smart factors with >= 2 views for "healthy"
    settle_keyframes: int = 3               # unhealthy for this many keyframes after a reset


@dataclasses.dataclass
class _Landmark:
    obs: list                     # [(keyframe index, StereoPoint2)] in the current factor
    slot: int | None = None       # the factor's index in the smoother's graph
    last_k: int = -1


def _finite_nav(nav) -> bool:
    return bool(np.all(np.isfinite(nav.pose().matrix())) and np.all(np.isfinite(nav.velocity())))


def loosened_imu_factor(factor, pim, bias_walk):
    """A copy of a CombinedImuFactor whose bias random walk is widened by `bias_walk` =
    (gyro rad/s/sqrt(s), accel m/s^2/sqrt(s)) over the factor's interval. The covariance is
    GTSAM's [rotation, position, velocity, accel bias, gyro bias]."""
    gyro_walk, accel_walk = bias_walk
    cov = np.array(pim.preintMeasCov(), dtype=float)
    dt = pim.deltaTij()
    cov[9:12, 9:12] += accel_walk ** 2 * dt * np.eye(3)
    cov[12:15, 12:15] += gyro_walk ** 2 * dt * np.eye(3)
    return factor.cloneWithNewNoiseModel(gtsam.noiseModel.Gaussian.Covariance(cov))


def imu_params(p: BackendParams) -> gtsam.PreintegrationCombinedParams:
    """Continuous-time covariances: the noise densities squared (GTSAM divides by dt)."""
    params = gtsam.PreintegrationCombinedParams.MakeSharedU(GRAVITY)
    s = p.imu_noise_scale
    params.setGyroscopeCovariance((s * p.gyro_noise_density) ** 2 * np.eye(3))
    params.setAccelerometerCovariance((s * p.accel_noise_density) ** 2 * np.eye(3))
    params.setIntegrationCovariance(p.integration_sigma ** 2 * np.eye(3))
    params.setBiasOmegaCovariance((s * p.gyro_random_walk) ** 2 * np.eye(3))
    params.setBiasAccCovariance((s * p.accel_random_walk) ** 2 * np.eye(3))
    return params


class VioBackend:
    """Keyframe smoother. `start` once (and after a reset), then `add_keyframe` per keyframe
    with the preintegrated IMU since the previous one."""

    def __init__(self, params: BackendParams, fx, fy, cx, cy, baseline, T_IL):
        self.p = params
        self.calibration = gtsam.Cal3_S2Stereo(fx, fy, 0.0, cx, cy, baseline)
        self.body_P_camera = gtsam.Pose3(np.asarray(T_IL, float))
        self.pim_params = imu_params(params)
        self._stereo_noise = gtsam.noiseModel.Isotropic.Sigma(3, params.pixel_sigma)
        sp = gtsam.SmartProjectionParams()
        sp.setLinearizationMode(gtsam.LinearizationMode.HESSIAN)
        sp.setDegeneracyMode(gtsam.DegeneracyMode.ZERO_ON_DEGENERACY)
        sp.setLandmarkDistanceThreshold(params.landmark_distance_threshold_m)
        sp.setDynamicOutlierRejectionThreshold(params.outlier_rejection_px)
        sp.setRankTolerance(1.0)
        sp.setEnableEPI(False)
        self._smart_params = sp
        self.resets = 0
        self.smoother = None
        self.k = -1
        self.t = None
        self.nav = None
        self.bias = gtsam.imuBias.ConstantBias()
        self.landmarks_in_graph = 0
        self.last_error = ""
        self._imu_factors = collections.deque(maxlen=8)   # (slot, factor, pim), newest last
        # Marginals of the newest keyframe (None until one): pose in the IMU's tangent space
        # [rotation, translation] (GTSAM's Pose3 order), velocity in W.
        self.pose_covariance = None
        self.velocity_covariance = None

    def new_pim(self) -> gtsam.PreintegratedCombinedMeasurements:
        return gtsam.PreintegratedCombinedMeasurements(self.pim_params, self.bias)

    @property
    def started(self) -> bool:
        return self.smoother is not None

    # -- start and reset -------------------------------------------------------------------

    def start(self, t: float, nav: gtsam.NavState, bias: gtsam.imuBias.ConstantBias,
              widen: float = 1.0):
        """A fresh smoother with priors on the first keyframe (nav, bias) at time t."""
        p = self.p
        isam = gtsam.ISAM2Params()
        isam.setRelinearizeThreshold(p.relinearize_threshold)
        isam.relinearizeSkip = 1
        self.smoother = gtsam.IncrementalFixedLagSmoother(p.smoother_lag_s, isam)
        self._landmarks: dict[int, _Landmark] = {}
        self._imu_factors.clear()
        self.k = 0
        self.t, self.nav, self.bias = float(t), nav, bias
        pose_sigmas = widen * np.array([p.prior_tilt_sigma, p.prior_tilt_sigma, p.prior_yaw_sigma]
                                       + [p.prior_position_sigma] * 3)
        graph = gtsam.NonlinearFactorGraph()
        graph.add(gtsam.PriorFactorPose3(X(0), nav.pose(),
                                         gtsam.noiseModel.Diagonal.Sigmas(pose_sigmas)))
        graph.add(gtsam.PriorFactorVector(V(0), nav.velocity(), gtsam.noiseModel.Isotropic.Sigma(
            3, widen * p.prior_velocity_sigma)))
        graph.add(gtsam.PriorFactorConstantBias(B(0), bias, gtsam.noiseModel.Diagonal.Sigmas(
            np.array([p.prior_accel_bias_sigma] * 3 + [p.prior_gyro_bias_sigma] * 3))))
        values = gtsam.Values()
        values.insert(X(0), nav.pose())
        values.insert(V(0), nav.velocity())
        values.insert(B(0), bias)
        self.smoother.update(graph, values, {X(0): t, V(0): t, B(0): t})
        self.landmarks_in_graph = 0

    def _reset(self, t, nav, reason: str, frame=None):
        """Restart at the IMU-predicted state (attitude and velocity less certain), or at the
        last good state if the prediction itself is not finite; `frame` is the new first."""
        self.resets += 1
        self.last_error = reason
        self.pose_covariance = self.velocity_covariance = None
        if not _finite_nav(nav):
            nav = self.nav
        self.start(t, nav, self.bias, widen=10.0)
        if frame is not None:
            self.observe_first(frame)

    # -- keyframes -------------------------------------------------------------------------

    def add_keyframe(self, t: float, pim, frame, bias_walk=None, loosen_recent: int = 0) -> bool:
        """Add keyframe k+1 at time t: IMU factor from k, stereo observations of `frame`
        (ids, uv, u_right with NaN for mono). `bias_walk` (gyro, accel): loosen the new IMU
        factor's bias walk, and the `loosen_recent` newest ones before it. Returns False when
        the smoother was reset."""
        prediction = pim.predict(self.nav, self.bias)
        if not _finite_nav(prediction) or not pim.deltaTij() > 0:
            self._reset(t, prediction, "no usable IMU between keyframes", frame)
            return False
        k0, k1 = self.k, self.k + 1
        graph = gtsam.NonlinearFactorGraph()
        imu_factor = gtsam.CombinedImuFactor(X(k0), V(k0), X(k1), V(k1), B(k0), B(k1), pim)
        if bias_walk is not None:
            imu_factor = loosened_imu_factor(imu_factor, pim, bias_walk)
        graph.add(imu_factor)
        values = gtsam.Values()
        values.insert(X(k1), prediction.pose())
        values.insert(V(k1), prediction.velocity())
        values.insert(B(k1), self.bias)
        to_remove, pending = self._landmark_factors(graph, k1, frame)
        relaxed = []     # (factor, pim): loosened copies of older IMU factors, added last
        if bias_walk is not None and loosen_recent > 0:
            factors = self.smoother.getFactors()
            for slot, factor, old_pim in list(self._imu_factors)[-loosen_recent:]:
                if slot is not None and factors.exists(slot):
                    to_remove.append(slot)
                    relaxed.append((loosened_imu_factor(factor, old_pim, bias_walk), old_pim))
            for factor, _ in relaxed:
                graph.add(factor)
        try:
            self.smoother.update(graph, values, {X(k1): t, V(k1): t, B(k1): t}, to_remove)
            new_slots = list(self.smoother.getISAM2Result().getNewFactorsIndices())
            for _ in range(self.p.extra_iterations):
                self.smoother.update()
            pose = self.smoother.calculateEstimatePose3(X(k1))
            velocity = self.smoother.calculateEstimateVector(V(k1))
            bias = self.smoother.calculateEstimateConstantBias(B(k1))
        except RuntimeError as e:     # IndeterminantLinearSystemException and kin
            lines = [ln for ln in str(e).splitlines() if ln.strip()] or [type(e).__name__]
            self._reset(t, prediction, f"smoother: {lines[0][:120]}", frame)
            return False
        problem = self._implausible(pose, velocity, bias, prediction)
        if problem:
            self._reset(t, prediction, problem, frame)
            return False
        # slot 0 of the new factors is the IMU factor; then the smart factors in order
        for lid, slot in zip(pending, new_slots[1:]):
            self._landmarks[lid].slot = slot
        if relaxed:                   # their entries now point at the loosened copies
            kept = [e for e in self._imu_factors if e[0] not in to_remove]
            self._imu_factors.clear()
            self._imu_factors.extend(kept + [(s, f, q) for s, (f, q) in
                                             zip(new_slots[1 + len(pending):], relaxed)])
        self._imu_factors.append((new_slots[0] if new_slots else None, imu_factor, pim))
        self._forget_marginalised()
        self.k, self.t = k1, float(t)
        self.nav, self.bias = gtsam.NavState(pose, velocity), bias
        self._marginals(k1)
        return True

    def _marginals(self, k: int):
        try:
            self.pose_covariance = np.array(self.smoother.marginalCovariance(X(k)))
            self.velocity_covariance = np.array(self.smoother.marginalCovariance(V(k)))
        except RuntimeError:          # an indeterminate marginal: say unknown, not stale
            self.pose_covariance = self.velocity_covariance = None

    def observe_first(self, frame):
        """The first keyframe's views (keyframe 0 has priors, no IMU factor): recorded so that
        the next keyframe already makes two-view factors of them."""
        for lid, (uL, v), uR in zip(frame.ids.tolist(), frame.uv.tolist(),
                                    frame.u_right.tolist()):
            self._landmarks[lid] = _Landmark(obs=[(self.k, gtsam.StereoPoint2(uL, uR, v))],
                                             last_k=self.k)

    def _landmark_factors(self, graph, k1, frame):
        to_remove, pending = [], []
        for lid, (uL, v), uR in zip(frame.ids.tolist(), frame.uv.tolist(), frame.u_right.tolist()):
            lm = self._landmarks.get(lid)
            if lm is None:
                lm = self._landmarks[lid] = _Landmark(obs=[])
            lm.obs.append((k1, gtsam.StereoPoint2(uL, uR, v)))
            lm.last_k = k1
            n_stereo = sum(1 for _, z in lm.obs if np.isfinite(z.uR()))
            if len(lm.obs) < 2 or n_stereo < 1:
                continue
            factor = gtsam_unstable.SmartStereoProjectionPoseFactor(
                self._stereo_noise, self._smart_params, self.body_P_camera)
            for k, z in lm.obs:
                factor.add(z, X(k), self.calibration)
            if lm.slot is not None:
                to_remove.append(lm.slot)
            graph.add(factor)
            pending.append(lid)
        return to_remove, pending

    def _forget_marginalised(self):
        """Drop the bookkeeping of factors iSAM2 deleted when their oldest pose left the
        window, and of landmarks no longer seen whose views are all gone."""
        factors = self.smoother.getFactors()
        oldest = self._oldest_key_index()
        in_graph = 0
        for lid in list(self._landmarks):
            lm = self._landmarks[lid]
            if lm.slot is not None and not factors.exists(lm.slot):
                lm.slot, lm.obs = None, []
            lm.obs = [(k, z) for k, z in lm.obs if k >= oldest] if lm.slot is None else lm.obs
            if lm.slot is None and not lm.obs:
                del self._landmarks[lid]
            elif lm.slot is not None:
                in_graph += 1
        self.landmarks_in_graph = in_graph

    def _oldest_key_index(self) -> int:
        keys = [gtsam.Symbol(key) for key in self.smoother.timestamps().keys()]
        indices = [s.index() for s in keys if chr(s.chr()) == "x"]
        return min(indices) if indices else self.k

    def _implausible(self, pose, velocity, bias, prediction) -> str:
        p = self.p
        values = np.concatenate([pose.matrix().ravel(), velocity, bias.vector()])
        if not np.all(np.isfinite(values)):
            return "non-finite estimate"
        if np.linalg.norm(velocity) > p.max_speed:
            return f"speed {np.linalg.norm(velocity):.1f} m/s"
        if (np.max(np.abs(bias.accelerometer())) > p.max_accel_bias
                or np.max(np.abs(bias.gyroscope())) > p.max_gyro_bias):
            return "bias out of range"
        jump = np.linalg.norm(pose.translation() - prediction.pose().translation())
        if jump > p.max_jump_m:
            return f"jump of {jump:.2f} m from the IMU prediction"
        return ""

    def healthy(self) -> bool:
        settled = self.resets == 0 or self.k >= self.p.settle_keyframes
        return self.started and settled and self.landmarks_in_graph >= self.p.min_landmarks
