"""A VIO run's trajectories for evo and its kind: `groundtruth.tum` beside GtsamVio's
`vio_frames.tum`, with the same stamps (simulation seconds) and the same frame (the body B in
W), and the aligned ATEs over those poses, so that

    evo_ape tum groundtruth.tum vio_frames.tum -a

prints `vio_ate_se3_rmse_m` of summary.json (estimation.vio.trajectory_metrics defines the
three ATEs). The truth at a frame's stamp is the true state logged at the down camera's frame
times (`true_state_at_frames`, the instant the cameras render) where one lies within 1 us of
it, else the 100 Hz `true_state` interpolated (linear position, slerp attitude).
"""

from __future__ import annotations

import numpy as np

from vioquad_drake.core.rotations import rotation_to_quat
from vioquad_drake.estimation.vio.trajectory_metrics import ate_rmse, interpolate_poses, write_tum

SAME_INSTANT_S = 1e-6


def vio_frames(built, root_context):
    """(t (n,), states (n, 13)) of GtsamVio's estimate after each processed stereo frame, or
    None without VIO (or before its first frame)."""
    vio = built.systems.get("vio")
    if vio is None:
        return None
    estimator = vio.estimator(vio.GetMyContextFromRoot(root_context))
    if estimator is None or not estimator.history:
        return None
    t = np.array([h[0] for h in estimator.history])
    return t, np.array([h[1] for h in estimator.history]).reshape(-1, 13)


def truth_at(arrays, t):
    """(positions (n, 3), q_WB (n, 4)) of the true body at the times `t` (inside the log)."""
    t = np.asarray(t, float)
    p = np.full((len(t), 3), np.nan)
    q = np.full((len(t), 4), np.nan)
    exact = np.zeros(len(t), bool)
    t_f, X_f = arrays.get("true_state_at_frames", (np.zeros(0), np.zeros((0, 13))))
    if len(t_f):
        j = np.clip(np.searchsorted(t_f, t), 0, len(t_f) - 1)
        before = np.clip(j - 1, 0, len(t_f) - 1)
        nearest = np.where(np.abs(t_f[before] - t) < np.abs(t_f[j] - t), before, j)
        exact = np.abs(t_f[nearest] - t) <= SAME_INSTANT_S
        p[exact], q[exact] = X_f[nearest[exact], 0:3], X_f[nearest[exact], 6:10]
    if not np.all(exact):
        t_s, X = arrays["true_state"]
        pos, R, inside = interpolate_poses(t[~exact], t_s, X[:, 0:3], X[:, 6:10])
        if not np.all(inside):
            raise ValueError("VIO frames outside the logged true state's time span")
        p[~exact], q[~exact] = pos, rotation_to_quat(R)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return p, q


def write_vio_trajectories(built, root_context, arrays, out) -> dict:
    """Writes OUT/groundtruth.tum for a run with VIO; returns the summary's aligned ATEs over
    the VIO's frames ({} without VIO)."""
    frames = vio_frames(built, root_context)
    if frames is None:
        return {}
    t, X = frames
    p_true, q_true = truth_at(arrays, t)
    write_tum(out / "groundtruth.tum", t, p_true, q_true)
    if len(t) < 3:
        return {}
    ate = ate_rmse(X[:, 0:3], p_true)
    return {k: ate[k] for k in ("vio_ate_se3_rmse_m", "vio_ate_posyaw_rmse_m")}
