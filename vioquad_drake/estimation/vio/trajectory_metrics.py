"""Trajectory files and errors for VIO: the TUM format, SE(3) (Umeyama) alignment, ATE,
RPE, final drift and yaw drift. Pure numpy; quaternions [w, x, y, z] as everywhere here."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from vioquad_drake.core.rotations import quat_to_rotation, rotation_yaw


def write_tum(path, t, p, q_wxyz):
    """`timestamp tx ty tz qx qy qz qw`, one pose per line (TUM RGB-D benchmark format)."""
    q = np.asarray(q_wxyz, float)
    rows = np.column_stack([t, p, q[:, 1:4], q[:, 0:1]])
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    np.savetxt(path, rows, fmt="%.9f", header="timestamp tx ty tz qx qy qz qw")


def read_tum(path):
    data = np.loadtxt(path, comments="#", ndmin=2)
    if data.shape[1] != 8:
        raise ValueError(f"{path}: expected 8 columns (timestamp tx ty tz qx qy qz qw)")
    return data[:, 0], data[:, 1:4], np.column_stack([data[:, 7], data[:, 4:7]])


def interpolate_poses(t_query, t, p, q_wxyz):
    """Positions (linear) and rotations (slerp) at t_query inside [t0, t_end]; the mask says
    which queries were inside."""
    t_query = np.asarray(t_query, float)
    inside = (t_query >= t[0]) & (t_query <= t[-1])
    tq = t_query[inside]
    pos = np.column_stack([np.interp(tq, t, p[:, i]) for i in range(3)])
    q = np.asarray(q_wxyz, float)
    slerp = Slerp(t, Rotation.from_quat(np.column_stack([q[:, 1:4], q[:, 0]])))
    return pos, slerp(tq).as_matrix(), inside


def umeyama(src, dst, with_scale=False):
    """(R, t, s) minimising sum |dst - (s R src + t)|^2 (Umeyama 1991)."""
    src, dst = np.asarray(src, float), np.asarray(dst, float)
    mu_s, mu_d = src.mean(axis=0), dst.mean(axis=0)
    xs, xd = src - mu_s, dst - mu_d
    U, S, Vt = np.linalg.svd(xd.T @ xs / len(src))
    D = np.eye(3)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:
        D[2, 2] = -1
    R = U @ D @ Vt
    s = np.trace(np.diag(S) @ D) / np.mean(np.sum(xs ** 2, axis=1)) if with_scale else 1.0
    return R, mu_d - s * R @ mu_s, s


def evaluate(t_est, p_est, q_est, t_gt, p_gt, q_gt, rpe_delta_s=1.0) -> dict:
    """Errors of an estimate against ground truth at the estimate's times.

    `ate_rmse_m`: after SE(3) alignment; `ate_rmse_unaligned_m`: in W as estimated (the VIO
    is initialised in W); `final_drift_m` and `final_drift_fraction` (of the distance travelled);
    `yaw_drift_deg` (final, unaligned); `rpe_trans_rmse_m` / `rpe_rot_rmse_deg` over
    `rpe_delta_s`."""
    p_true, R_true, inside = interpolate_poses(t_est, t_gt, p_gt, q_gt)
    t = np.asarray(t_est, float)[inside]
    p = np.asarray(p_est, float)[inside]
    R = quat_to_rotation(np.asarray(q_est, float)[inside]
                         / np.linalg.norm(np.asarray(q_est, float)[inside], axis=1, keepdims=True))
    if len(t) < 3:
        raise ValueError("fewer than 3 estimated poses inside the ground truth's time span")
    Ra, ta, _ = umeyama(p, p_true)
    aligned = p @ Ra.T + ta
    err_aligned = np.linalg.norm(aligned - p_true, axis=1)
    err = np.linalg.norm(p - p_true, axis=1)
    distance = float(np.sum(np.linalg.norm(np.diff(p_true, axis=0), axis=1)))
    dyaw = np.angle(np.exp(1j * (rotation_yaw(R) - rotation_yaw(R_true))))
    out = dict(poses=int(len(t)), duration_s=float(t[-1] - t[0]), distance_m=distance,
               ate_rmse_m=float(np.sqrt(np.mean(err_aligned ** 2))),
               ate_rmse_unaligned_m=float(np.sqrt(np.mean(err ** 2))),
               final_drift_m=float(err[-1]),
               final_drift_fraction=float(err[-1] / distance) if distance > 0 else None,
               yaw_drift_deg=float(np.degrees(dyaw[-1])),
               max_yaw_error_deg=float(np.degrees(np.max(np.abs(dyaw)))))
    j = np.searchsorted(t, t + rpe_delta_s)
    i = np.flatnonzero(j < len(t))
    if len(i):
        j = j[i]
        trans_err, rot_err = [], []
        for a, b in zip(i, j):
            dR_est = R[a].T @ R[b]
            dp_est = R[a].T @ (p[b] - p[a])
            dR_true = R_true[a].T @ R_true[b]
            dp_true = R_true[a].T @ (p_true[b] - p_true[a])
            E = dR_true.T @ dR_est
            trans_err.append(np.linalg.norm(dR_true.T @ (dp_est - dp_true)))
            rot_err.append(np.arccos(np.clip((np.trace(E) - 1) / 2, -1, 1)))
        out.update(rpe_delta_s=float(rpe_delta_s),
                   rpe_trans_rmse_m=float(np.sqrt(np.mean(np.square(trans_err)))),
                   rpe_rot_rmse_deg=float(np.degrees(np.sqrt(np.mean(np.square(rot_err))))))
    return out
