"""The stereo-inertial estimator of GtsamVio as a plain event-driven object, shared by the
LeafSystem (online) and `vioquad vio` (offline), so that both compute the same thing.

Feed it in time order: `add_imu(t, accel, gyro)` (specific force and rates on the IMU's
axes) and `add_stereo(t, left, right)` (or the measurement-level `add_features(t, features)`);
read `state_estimate()` (the 13-state of the body B
in W, propagated with the IMU to the newest sample) and `status()`.

Initialisation at rest: the newest `init.rest.duration_s` of IMU still (its 0.1 s block
means, so that rotor vibration averages out; core/rest_test.py) and the camera seeing no
motion (tracks of a front end of its own, before the smoother starts). Then roll and pitch
come from the mean specific force, yaw and position are the given initial ones (the
scenario's: W has its origin on the ground below take-off), the gyro bias is the mean rate
(however large: the image, not a gyro threshold, said it is not a rotation) and the
accelerometer bias the magnitude error along gravity. Where the data never rests
(`init.in_motion`): gravity, velocity and the gyro bias from the first stereo keyframes and the
IMU preintegrated between them (motion_init.py). The first stereo frame after that is
keyframe 0.

IMU samples are held (zero-order) until the next one; a frame at time t integrates the held
sample up to t exactly, so keyframe intervals are exact whatever the rates.
"""

from __future__ import annotations

import collections
import dataclasses
import time

import gtsam
import numpy as np

from vioquad_drake.core.port_types import GRAVITY, VioStatus
from vioquad_drake.core.rest_test import RestTest, block_stats, still
from pydrake.math import RotationMatrix

from vioquad_drake.core.rotations import rot_exp, rotation_to_quat, rotation_yaw, skew
from vioquad_drake.estimation.vio.consistency import (ConsistencyMonitor, ConsistencyParams,
                                                      innovation_covariance, motion_innovation)
from vioquad_drake.estimation.vio.motion_init import ImageMotion, initialise_in_motion
from vioquad_drake.estimation.vio.stereo_front_end import FrontEndParams, StereoFrontEnd
from vioquad_drake.estimation.vio.stereo_rig import StereoRig, to_gray
from vioquad_drake.estimation.vio.vio_backend import BackendParams, VioBackend


@dataclasses.dataclass(frozen=True)
class InitParams:
    rest: RestTest = RestTest()          # core/rest_test.py, shared with the fallback estimator
    in_motion: bool = True
    motion_keyframes: int = 6
    motion_min_span_s: float = 1.0

    @classmethod
    def from_config(cls, c) -> "InitParams":
        """From `scenario.VioInitConfig`."""
        rest = RestTest(duration_s=c.duration_s, block_s=c.block_s,
                        max_accel_block_std=c.max_accel_block_std,
                        max_gyro_block_std=c.max_gyro_block_std,
                        max_gravity_error=c.max_gravity_error,
                        max_image_motion_px=c.max_image_motion_px,
                        max_gyro_mean_imu_only=c.max_gyro_mean_imu_only)
        return cls(rest=rest, in_motion=c.in_motion, motion_keyframes=c.motion_keyframes,
                   motion_min_span_s=c.motion_min_span_s)


# The front end that watches the images before the smoother starts: the gyro's rotation as
# its prediction has the bias in it (up to ~3 px a frame), so the 2-point RANSAC is wide and the
# keyframes' PnP (1 px, then 3 px) does the rejecting.
PRE_INIT_RANSAC_PX = 8.0
IMU_LOG_S = 4.0                        # IMU kept for the in-motion initialisation (at least), s


@dataclasses.dataclass(frozen=True)
class VioParams:
    frontend: FrontEndParams = FrontEndParams()
    backend: BackendParams = BackendParams()
    init: InitParams = InitParams()
    consistency: ConsistencyParams = ConsistencyParams()
    vision: bool = True                  # False: IMU-only propagation after initialisation
    # Each IMU sample is the mean over the period before it (`sensors.imu.sampling: mean`, a
    # recording's imu0/sensor.yaml `sampling: mean`), not the value at its instant.
    imu_interval_means: bool = False

    @classmethod
    def from_configs(cls, vio_config, imu_config=None, vision: bool = True) -> "VioParams":
        """From `scenario.VioConfig` (and the IMU's noise and sampling from
        `scenario.ImuConfig`)."""
        backend = dict(smoother_lag_s=vio_config.smoother_lag_s,
                       pixel_sigma=vio_config.pixel_sigma,
                       imu_noise_scale=vio_config.imu_noise_scale)
        if imu_config is not None:
            backend.update(gyro_noise_density=imu_config.gyro_noise_density,
                           accel_noise_density=imu_config.accel_noise_density,
                           gyro_random_walk=imu_config.gyro_random_walk,
                           accel_random_walk=imu_config.accel_random_walk)
        return cls(frontend=FrontEndParams.from_config(vio_config),
                   backend=BackendParams(**backend),
                   init=InitParams.from_config(vio_config.init),
                   consistency=ConsistencyParams.from_config(vio_config), vision=vision,
                   imu_interval_means=imu_config is not None and imu_config.sampling == "mean")


def gravity_aligned_rotation(f_B, yaw: float) -> np.ndarray:
    """R_WB with the given Z-Y-X yaw whose z axis is along the measured specific force f_B
    at rest (f_B = R_WB^T [0, 0, g])."""
    fx, fy, fz = np.asarray(f_B, float) / np.linalg.norm(f_B)
    roll = np.arctan2(fy, fz)
    pitch = np.arctan2(-fx, np.hypot(fy, fz))
    cr, sr, cp, sp, cy, sy = (np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch),
                              np.cos(yaw), np.sin(yaw))
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return Rz @ Ry @ Rx


class VioEstimator:
    def __init__(self, rig: StereoRig, params: VioParams = VioParams(), T_BI=np.eye(4),
                 initial_position=(0.0, 0.0, 0.0), initial_yaw: float = 0.0,
                 initial_pose_at=None):
        """`T_BI`: the IMU in the body frame. The body's pose at initialisation is
        (initial_position, initial_yaw), or `initial_pose_at(t) -> (position, yaw)`."""
        self.rig, self.p = rig, params
        self.T_BI = np.asarray(T_BI, float)
        self.T_IB = np.linalg.inv(self.T_BI)
        self.initial_position = np.asarray(initial_position, float)
        self.initial_yaw = float(initial_yaw)
        self._initial_pose_at = initial_pose_at
        self.frontend = StereoFrontEnd(rig, params.frontend)
        self.init_frontend = StereoFrontEnd(rig, dataclasses.replace(
            params.frontend, ransac_threshold_px=max(params.frontend.ransac_threshold_px,
                                                     PRE_INIT_RANSAC_PX)))
        self._image_motion = ImageMotion(params.init.rest.duration_s)
        self._imu_log = collections.deque()           # (t, accel, gyro) before initialisation
        self._R_raw = np.eye(3)                       # the raw gyro's attitude, pre-init
        self._R_raw_frame = np.eye(3)                 # ... at the previous pre-init frame
        self._motion_keyframes = []                   # (t, T_C0_L) for the in-motion init
        self.init_method = None                       # "rest" or "motion"
        self.init_bias = None                         # (accel, gyro) the smoother started with
        self.consistency = ConsistencyMonitor(params.consistency)
        self.backend = VioBackend(params.backend, rig.fx, rig.fy, rig.cx, rig.cy,
                                  rig.baseline, rig.T_IL)
        self._pending = collections.deque()           # frames waiting for the next IMU sample
        self.history: list = []                       # (t, state_estimate) after each frame
        self._held = None                             # newest IMU sample (t, accel, gyro)
        self._t_integrated = None
        self._kf_pim = None                           # since the newest keyframe
        self._R_kf_prev_frame = np.eye(3)
        self.frames = 0
        self.keyframes = 0
        self.last_frame_ms = 0.0
        self.frontend_ms: list[float] = []
        self.backend_ms: list[float] = []          # per keyframe
        self.frame_ms: list[float] = []            # front + back end, per frame
        self.tracked = 0
        self.t_init = None
        self.nonfinite_outputs = 0
        self._last_output = None

    # -- inputs ----------------------------------------------------------------------------

    def add_imu(self, t: float, accel, gyro):
        accel, gyro = np.asarray(accel, float), np.asarray(gyro, float)
        if not (np.all(np.isfinite(accel)) and np.all(np.isfinite(gyro))):
            return                                    # a lost sample: hold the previous one
        if self._held is not None and t <= self._held[0]:
            return
        sample = (float(t), accel, gyro)
        if not self.initialised and self._held is not None:
            rate = gyro if self.p.imu_interval_means else self._held[2]   # over (t_held, t]
            self._R_raw = self._R_raw @ rot_exp(rate * (t - self._held[0]))
        while self._pending and self._pending[0][0] <= t:
            t_c, measure, sees = self._pending.popleft()
            self._integrate(self._held, sample, t_c)
            self._process(t_c, measure, sees)
        self._integrate(self._held, sample, t)
        self._held = sample
        if not self.initialised:
            self._imu_log.append(sample)
            keep = max(IMU_LOG_S, self.p.init.rest.duration_s + 0.1)   # the rest window too
            while self._imu_log and self._imu_log[0][0] < t - keep:
                self._imu_log.popleft()

    def add_stereo(self, t: float, left, right):
        """A stereo frame captured at t. It is processed once the IMU sample at or after t is
        in (so that the motion up to t is integrated exactly): now if there is one, else on
        the next `add_imu`. Returns the StereoFrame when processed now."""
        t = float(t)
        if self.p.vision and left is not None:
            # own grey copies: a frame may wait, and Drake's image memory is not ours to keep
            left, right = to_gray(left).copy(), to_gray(right).copy()
        # a capture without images shows nothing to the rest test
        return self._queue(t, lambda fe, R, T: fe.process(t, left, right, R, T),
                           sees=left is not None)

    def add_features(self, t: float, features):
        """A measurement-level stereo capture at t (core.measurements.StereoFeatures): the
        front end's `process_tracks` takes it where KLT and matching would end; queued and
        processed as `add_stereo`'s frames."""
        t = float(t)
        return self._queue(t, lambda fe, R, T: fe.process_tracks(t, features, R, T))

    def _queue(self, t: float, measure, sees: bool = True):
        """A capture at t: processed now if an IMU sample at or after t is held, else queued.
        `measure(front_end, R_prev_cur, T)` runs a front end (on images or measured tracks)."""
        if self._held is not None and t <= self._held[0]:
            return self._process(t, measure, sees)
        self._pending.append((t, measure, sees))
        return None

    def flush(self):
        """Process frames still waiting for IMU (end of data), holding the newest sample."""
        while self._pending:
            t_c, measure, sees = self._pending.popleft()
            if self._held is not None:
                self._integrate(self._held, self._held, t_c)
            self._process(t_c, measure, sees)

    def _process(self, t: float, measure, sees: bool = True):
        if not self.initialised:
            if not self._try_initialise(t, measure, sees):
                return None
        elif self.backend.t is not None and t <= self.backend.t:
            return None
        start = time.perf_counter()
        first = self.frames == 0
        R_kf_cur = np.eye(3) if first else self._kf_pim.deltaRij().matrix()
        R_prev_cur = self._R_kf_prev_frame.T @ R_kf_cur
        frame = None
        if self.p.vision:
            R = None if first else R_prev_cur
            T = None if first else self._motion_since_keyframe()
            frame = measure(self.frontend, R, T)
            self.tracked = len(frame.ids)
        t_front = time.perf_counter()
        if first:
            self._R_kf_prev_frame = np.eye(3)
            if frame is not None:
                self.backend.observe_first(frame)
        elif frame is not None and frame.keyframe:
            jump = self._check_consistency(t, T, frame)
            c = self.p.consistency
            walk = (c.adapt_gyro_walk, c.adapt_accel_walk) if self.consistency.adapting(t) else None
            # on a jump, loosen the factors since the window's first keyframe as well
            self.backend.add_keyframe(t, self._kf_pim, frame, bias_walk=walk,
                                      loosen_recent=c.window_keyframes if jump else 0)
            self.keyframes += 1
            self._kf_pim = self.backend.new_pim()
            self._R_kf_prev_frame = np.eye(3)
        else:
            self._R_kf_prev_frame = R_kf_cur
        end = time.perf_counter()
        self.frames += 1
        self.frontend_ms.append((t_front - start) * 1e3)
        if frame is not None and frame.keyframe and not first:
            self.backend_ms.append((end - t_front) * 1e3)
        self.last_frame_ms = (end - start) * 1e3
        self.frame_ms.append(self.last_frame_ms)
        self.history.append((t, self.state_estimate()))
        return frame

    def _check_consistency(self, t, T_kf_cur, frame) -> bool:
        """Vision's motion since the keyframe against the IMU's prediction T_kf_cur (the
        ConsistencyMonitor's test); True on a detected bias jump."""
        innovation = covariance = None
        if frame.vision_T_cur_kf is not None and T_kf_cur is not None:
            innovation = np.concatenate(motion_innovation(T_kf_cur, frame.vision_T_cur_kf,
                                                          self.rig.T_IL))
            covariance = innovation_covariance(frame.vision_covariance, self.rig.T_IL,
                                               self.p.consistency)
        cov = self.backend.pose_covariance
        sigma = float(np.sqrt(np.max(np.diag(cov)[3:6]))) if cov is not None else None
        return self.consistency.keyframe(t, innovation, covariance, sigma,
                                         strict=frame.vision_strict)

    def _motion_since_keyframe(self):
        """T_kf_cur (4x4) of the IMU frame, predicted by preintegration from the keyframe."""
        if self._kf_pim.deltaTij() <= 0:
            return np.eye(4)
        nav_kf = self.backend.nav
        nav = self._kf_pim.predict(nav_kf, self.backend.bias)
        return nav_kf.pose().between(nav.pose()).matrix()

    # -- IMU bookkeeping -------------------------------------------------------------------

    def _integrate(self, a, b, t_end: float):
        """Integrate from the last integrated time to t_end, inside the interval between
        samples a and b. Point samples: the rates and specific force interpolated linearly to
        the middle of the step, the midpoint rule (second order; a zero-order hold of the
        samples lags by half a sample, a bias GTSAM's noise model cannot absorb). Interval
        means: b's values, the mean over (a, b] (the midpoint rule between two means would lag
        by half a sample)."""
        t0 = self._t_integrated
        if t0 is None or a is None:
            self._t_integrated = float(t_end)
            return
        dt = t_end - t0
        if dt <= 0:
            return
        if self._kf_pim is not None:
            if self.p.imu_interval_means:
                accel, gyro = b[1], b[2]
            else:
                span = b[0] - a[0]
                lam = 0.0 if span <= 0 else np.clip((t0 + 0.5 * dt - a[0]) / span, 0.0, 1.0)
                accel = (1 - lam) * a[1] + lam * b[1]
                gyro = (1 - lam) * a[2] + lam * b[2]
            # GTSAM rotates the step's specific force with the attitude at its start: give it
            # the mid-step force seen from there (first order in the half-step rotation)
            w = gyro - self._kf_pim.biasHat().gyroscope()
            accel = accel + (skew(w) @ accel) * (0.5 * dt)
            self._kf_pim.integrateMeasurement(accel, gyro, dt)
        self._t_integrated = float(t_end)

    # -- initialisation --------------------------------------------------------------------

    @property
    def initialised(self) -> bool:
        return self.backend.started

    def _rest_window(self) -> list:
        """The newest `rest.duration_s` of the IMU log: the rest test's samples."""
        log = self._imu_log
        if not log:
            return []
        t0 = log[-1][0] - self.p.init.rest.duration_s - 1e-9
        return [s for s in log if s[0] >= t0]

    def at_rest(self, image_motion_px: float | None = None) -> bool:
        """The IMU window passes the rest test, and the camera saw no motion over it
        (`image_motion_px`; None: run IMU-only, no camera to ask)."""
        rest = self.p.init.rest
        w = self._rest_window()
        if len(w) < 2 or w[-1][0] - w[0][0] < rest.duration_s - 0.02:
            return False
        rate = (len(w) - 1) / (w[-1][0] - w[0][0])
        stats = block_stats([s[1] for s in w], [s[2] for s in w], rate, rest)
        return still(stats, rest, image_motion_px)

    def _try_initialise(self, t: float, measure, sees: bool) -> bool:
        """A frame before the smoother has started: its own front end tracks it (for the
        image motion and the in-motion keyframes), then at rest or in motion if it can."""
        frame = None
        sees = sees and self.p.vision
        if sees:
            R_prev_cur = self._R_raw_frame.T @ self._R_raw
            self._R_raw_frame = self._R_raw
            frame = measure(self.init_frontend, R_prev_cur, None)
            self._image_motion.add(t, frame.ids, frame.uv)
        motion = self._image_motion.motion_px() if sees else None
        if self.at_rest(motion):
            self._initialise_at_rest(t)
        elif not (frame is not None and frame.keyframe and self.p.init.in_motion
                  and self._initialise_in_motion(t, frame)):
            return False
        self.init_frontend = self._image_motion = None
        self._imu_log.clear()
        self._motion_keyframes = []
        self.t_init = float(t)
        return True

    def _start(self, t: float, R_WI, p_WI, v_WI, bias):
        self._t_integrated = t
        self.backend.start(t, gtsam.NavState(gtsam.Rot3(R_WI), p_WI, v_WI), bias)
        self.init_bias = (np.array(bias.accelerometer()), np.array(bias.gyroscope()))
        self._kf_pim = self.backend.new_pim()

    def _initialise_at_rest(self, t: float):
        if self._initial_pose_at is not None:
            position, yaw = self._initial_pose_at(t)
            self.initial_position, self.initial_yaw = np.asarray(position, float), float(yaw)
        window = self._rest_window()
        acc = np.mean([s[1] for s in window], axis=0)
        gyr = np.mean([s[2] for s in window], axis=0)
        R_IB = self.T_IB[:3, :3]
        R_WB = gravity_aligned_rotation(R_IB.T @ acc, self.initial_yaw)
        R_WI = R_WB @ self.T_BI[:3, :3]
        p_WI = self.initial_position + R_WB @ self.T_BI[:3, 3]
        g_I = R_WI.T @ np.array([0.0, 0.0, GRAVITY])
        self._start(t, R_WI, p_WI, np.zeros(3), gtsam.imuBias.ConstantBias(acc - g_I, gyr))
        self.init_method = "rest"

    def _initialise_in_motion(self, t: float, frame) -> bool:
        """Collect the pre-init front end's keyframes (poses chained from vision's PnP; a
        keyframe without consensus starts the chain again) and align them with the IMU."""
        kfs = self._motion_keyframes
        if not kfs or frame.vision_T_cur_kf is None:
            kfs[:] = [(t, np.eye(4))]
            return False
        kfs.append((t, kfs[-1][1] @ np.linalg.inv(frame.vision_T_cur_kf)))
        ip = self.p.init
        del kfs[:max(0, len(kfs) - ip.motion_keyframes)]
        if len(kfs) < ip.motion_keyframes or kfs[-1][0] - kfs[0][0] < ip.motion_min_span_s:
            return False
        if not self._imu_log or self._imu_log[0][0] > kfs[0][0]:
            return False
        imu = (np.array([s[0] for s in self._imu_log]), np.array([s[1] for s in self._imu_log]),
               np.array([s[2] for s in self._imu_log]))
        result = initialise_in_motion(imu, [k[0] for k in kfs], [k[1] for k in kfs],
                                      self.rig.T_IL, lambda R_WpI: self._place(t, R_WpI))
        if result is None:
            kfs[:] = kfs[-1:]
            return False
        self._start(t, result.R_WI, result.p_WI, result.v_WI,
                    gtsam.imuBias.ConstantBias(np.zeros(3), result.gyro_bias))
        self.init_method = "motion"
        return True

    def _place(self, t: float, R_WpI):
        """(R_WW', p_WI): the yaw of W' turned so that the body has the initial yaw, and the
        body at the initial position (both the caller's: given, or from ground truth)."""
        if self._initial_pose_at is not None:
            position, yaw = self._initial_pose_at(t)
            self.initial_position, self.initial_yaw = np.asarray(position, float), float(yaw)
        R_WpB = R_WpI @ self.T_IB[:3, :3]
        R_WWp = RotationMatrix.MakeZRotation(self.initial_yaw - float(rotation_yaw(R_WpB))).matrix()
        p_WI = self.initial_position + R_WWp @ R_WpB @ self.T_BI[:3, 3]
        return R_WWp, p_WI

    # -- outputs ---------------------------------------------------------------------------

    def nav_state_I(self):
        """(R_WI, p_WI, v_WI, omega_I) at the newest integrated time."""
        if not self.initialised:
            return None
        nav = self._kf_pim.predict(self.backend.nav, self.backend.bias) \
            if self._kf_pim.deltaTij() > 0 else self.backend.nav
        omega = (self._held[2] - self.backend.bias.gyroscope()) if self._held is not None \
            else np.zeros(3)
        return nav.attitude().matrix(), nav.position(), nav.velocity(), omega

    def state_estimate(self) -> np.ndarray:
        """[r_W, v_W, q_WB, omega_B] of the body; before initialisation the initial pose at
        rest (attitude from the newest specific force when there is one)."""
        R_IB, p_IB = self.T_IB[:3, :3], self.T_IB[:3, 3]
        nav = self.nav_state_I()
        if nav is None:
            if self._held is not None and np.linalg.norm(self._held[1]) > 1.0:
                R_WB = gravity_aligned_rotation(R_IB.T @ self._held[1], self.initial_yaw)
            else:
                R_WB = gravity_aligned_rotation([0, 0, 1], self.initial_yaw)
            omega_B = R_IB.T @ self._held[2] if self._held is not None else np.zeros(3)
            self._last_output = np.concatenate([self.initial_position, np.zeros(3),
                                                rotation_to_quat(R_WB)[0], omega_B])
            return self._last_output.copy()
        R_WI, p_WI, v_WI, omega_I = nav
        R_WB = R_WI @ R_IB
        p_WB = p_WI + R_WI @ p_IB
        v_WB = v_WI + R_WI @ (skew(omega_I) @ p_IB)
        out = np.concatenate([p_WB, v_WB, rotation_to_quat(R_WB)[0], R_IB.T @ omega_I])
        if not np.all(np.isfinite(out)):            # never hand out NaN: hold the last one
            self.nonfinite_outputs += 1
            return self._last_output.copy()
        self._last_output = out
        return out

    def status(self) -> VioStatus:
        b = self.backend
        c = self.consistency
        return VioStatus(initialised=self.initialised,
                         healthy=bool(self.initialised and (not self.p.vision or (
                             b.healthy() and c.healthy))),
                         consistency_chi2=float(c.chi2), bias_jumps=int(c.jumps),
                         bias_adapting=bool(c.adapting(b.t if b.t is not None else 0.0)),
                         health_reason=c.reason,
                         tracked_features=int(self.tracked), keyframes=int(self.keyframes),
                         last_update_ms=float(self.last_frame_ms), resets=int(b.resets),
                         landmarks=int(b.landmarks_in_graph), t_initialised=self.t_init,
                         **self.body_covariances())

    def body_covariances(self) -> dict:
        """The backend's IMU marginals moved to the body: T_WB = T_WI T_IB, so a right
        perturbation xi_I of the IMU's pose is Ad(T_BI) xi_I of the body's."""
        b = self.backend
        if b.pose_covariance is None or b.velocity_covariance is None:
            return {}
        Ad = gtsam.Pose3(self.T_BI).AdjointMap()
        return {"pose_covariance": Ad @ b.pose_covariance @ Ad.T,
                "velocity_covariance": np.array(b.velocity_covariance)}

