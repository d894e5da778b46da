"""GtsamVio's estimator over a EuRoC ASL folder, offline: the same `VioEstimator` as the
LeafSystem, fed the dataset's IMU and stereo frames in time order (an IMU sample before a
frame of the same time, as online)."""

from __future__ import annotations

import concurrent.futures
import dataclasses

import cv2
import numpy as np

from vioquad_drake.core.rotations import quat_to_yaw
from vioquad_drake.estimation.vio.euroc_dataset import EurocDataset, EurocError
from vioquad_drake.estimation.vio.vio_estimator import VioEstimator, VioParams


@dataclasses.dataclass
class OfflineResult:
    t: np.ndarray                 # (n,) s from the first IMU sample, at processed frames
    states: np.ndarray            # (n, 13) [r, v, q_WB, omega_B] of the body in W
    t0_ns: int                    # the dataset's first IMU stamp
    frontend_ms: np.ndarray       # per frame
    backend_ms: np.ndarray        # per keyframe
    frame_ms: np.ndarray          # front + back end, per frame
    keyframes: int
    resets: int
    t_initialised: float | None
    init_method: str | None       # "rest" or "motion"
    init_gyro_bias: np.ndarray | None
    healthy: np.ndarray           # (n,) bool

    @property
    def stamps_ns(self) -> np.ndarray:
        return self.t0_ns + np.round(self.t * 1e9).astype(np.int64)


def _read(path, needed=True):
    if not needed:
        return None
    image = cv2.imread(path, cv2.IMREAD_UNCHANGED)
    if image is None:
        raise EurocError(f"{path}: not a readable image")
    return image


def params_for(dataset: EurocDataset, params: VioParams) -> VioParams:
    """The dataset's IMU noise and sampling (imu0/sensor.yaml) replace the defaults where
    given."""
    n = dataset.imu.noise
    keys = dict(gyro_noise_density="gyroscope_noise_density",
                gyro_random_walk="gyroscope_random_walk",
                accel_noise_density="accelerometer_noise_density",
                accel_random_walk="accelerometer_random_walk")
    backend = dataclasses.replace(params.backend, **{a: n[b] for a, b in keys.items() if b in n})
    return dataclasses.replace(params, backend=backend,
                               imu_interval_means=dataset.imu.sampling == "mean")


def initial_pose_from_ground_truth(dataset: EurocDataset):
    """t -> (position, yaw) of the body from the ground truth (nearest sample), or None."""
    poses = dataset.body_poses()
    if poses is None:
        return None
    t_gt, p, q = poses

    def at(t):
        i = int(np.clip(np.searchsorted(t_gt, t), 0, len(t_gt) - 1))
        return p[i], quat_to_yaw(q[i])
    return at


def run_dataset(root, params: VioParams = VioParams(), drop_fraction: float = 0.0,
                drop_seed: int = 0, use_ground_truth_start: bool = True,
                initial_pose=None, progress=None, dataset: EurocDataset | None = None,
                rig=None) -> OfflineResult:
    """Run the estimator over a dataset. `drop_fraction` of the stereo frames are skipped at
    random (seeded). The body's start pose is `initial_pose` = (position, yaw) when given,
    else the ground truth's when present and asked for, else the origin with zero yaw.
    `rig` (a StereoRig) replaces the dataset's camera calibration, and then `params` keep
    their IMU noise too (a replay of a simulated flight with the scenario's own sensors)."""
    ds = dataset or EurocDataset(root)
    if rig is None:
        params = params_for(ds, params)
        rig = ds.stereo_rig()
    if initial_pose is not None:
        position, yaw = np.asarray(initial_pose[0], float), float(initial_pose[1])
        pose_at = lambda t: (position, yaw)          # noqa: E731
    else:
        pose_at = initial_pose_from_ground_truth(ds) if use_ground_truth_start else None
    est = VioEstimator(rig, params, T_BI=ds.imu.T_BS, initial_pose_at=pose_at)
    frames = ds.stereo_pairs()
    if drop_fraction > 0:
        keep = np.random.default_rng(drop_seed).random(len(frames)) >= drop_fraction
        frames = [f for f, k in zip(frames, keep) if k]
    t_imu = ds.seconds(ds.imu.stamps_ns)
    healthy = []
    i = 0
    load = params.vision                          # IMU-only needs no images

    def read_pair(f):
        return _read(f[1], load), _read(f[2], load)
    with concurrent.futures.ThreadPoolExecutor(max_workers=1) as pool:
        # read ahead: decoding a frame overlaps processing the previous one
        pending = [pool.submit(read_pair, f) for f in frames[:2]]
        for n, (t, _, _) in enumerate(frames):
            left, right = pending.pop(0).result()
            if n + 2 < len(frames):
                pending.append(pool.submit(read_pair, frames[n + 2]))
            while i < len(t_imu) and t_imu[i] <= t:
                est.add_imu(t_imu[i], ds.imu.accel[i], ds.imu.gyro[i])
                i += 1
            processed = len(est.history)
            est.add_stereo(t, left, right)
            if i < len(t_imu):            # the next sample completes the frame's interval
                est.add_imu(t_imu[i], ds.imu.accel[i], ds.imu.gyro[i])
                i += 1
            if len(est.history) > processed:
                healthy.append(est.status().healthy)
            if progress is not None:
                progress(t, len(frames))
    est.flush()
    healthy += [est.status().healthy] * (len(est.history) - len(healthy))
    out_t = [h[0] for h in est.history]
    out_x = [h[1] for h in est.history]
    st = est.status()
    return OfflineResult(t=np.asarray(out_t), states=np.asarray(out_x).reshape(-1, 13),
                         t0_ns=ds.t0_ns, frontend_ms=np.asarray(est.frontend_ms),
                         backend_ms=np.asarray(est.backend_ms),
                         frame_ms=np.asarray(est.frame_ms), keyframes=st.keyframes,
                         resets=st.resets, t_initialised=st.t_initialised,
                         init_method=est.init_method,
                         init_gyro_bias=None if est.init_bias is None else est.init_bias[1],
                         healthy=np.asarray(healthy, bool))


def evaluate_against_ground_truth(dataset: EurocDataset, result: OfflineResult, **kwargs):
    from vioquad_drake.estimation.vio.trajectory_metrics import evaluate
    poses = dataset.body_poses()
    if poses is None or len(result.t) < 3:
        return None
    t_gt, p_gt, q_gt = poses
    return evaluate(result.t, result.states[:, 0:3], result.states[:, 6:10], t_gt, p_gt, q_gt,
                    **kwargs)
