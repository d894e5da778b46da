"""Trajectory files and errors for VIO: the TUM format, SE(3) (Umeyama) and position + yaw
alignment, ATE, RPE, final drift and yaw drift. Pure numpy; quaternions [w, x, y, z] as
everywhere here.

The three ATEs (RMS position error against truth at the estimate's times) differ in the
alignment applied to the estimate first, and say it in their names:
- `vio_ate_rmse_m`: none, in W as estimated (the VIO starts in W; what a landing depends on);
- `vio_ate_se3_rmse_m`: the rotation and translation minimising the error (Umeyama, no scale;
  `evo_ape ... -a`);
- `vio_ate_posyaw_rmse_m`: a translation and a rotation about z only, the 4 degrees of freedom
  a visual-inertial estimate cannot observe (Zhang and Scaramuzza 2018, "posyaw")."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from vioquad_drake.core.rotations import quat_to_rotation, rotation_yaw


def write_tum(path, t, p, q_wxyz):
    """`timestamp tx ty tz qx qy qz qw`, one pose per line (TUM RGB-D benchmark format). `t`:
    seconds, or integer nanoseconds (written exactly as seconds: a float of an epoch stamp
    keeps only ~0.2 us)."""
    q = np.asarray(q_wxyz, float)
    rows = np.column_stack([p, q[:, 1:4], q[:, 0:1]])
    t = np.asarray(t)
    if np.issubdtype(t.dtype, np.integer):
        stamps = [f"{int(ns) // 10**9}.{int(ns) % 10**9:09d}" for ns in t]
    else:
        stamps = [f"{v:.9f}" for v in t.astype(float)]
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    lines = ["# timestamp tx ty tz qx qy qz qw"] + [
        stamp + " " + " ".join(f"{v:.9f}" for v in row) for stamp, row in zip(stamps, rows)]
    Path(path).write_text("\n".join(lines) + "\n")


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


def align_position_yaw(src, dst):
    """(R, t) with R a rotation about z minimising sum |dst - (R src + t)|^2: the closed form
    of the yaw from the centred horizontal components, then the translation of the means."""
    src, dst = np.asarray(src, float), np.asarray(dst, float)
    mu_s, mu_d = src.mean(axis=0), dst.mean(axis=0)
    xs, xd = src - mu_s, dst - mu_d
    yaw = np.arctan2(np.sum(xs[:, 0] * xd[:, 1] - xs[:, 1] * xd[:, 0]),
                     np.sum(xs[:, 0] * xd[:, 0] + xs[:, 1] * xd[:, 1]))
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return R, mu_d - R @ mu_s


def ate_rmse(p_est, p_true) -> dict:
    """The three ATEs of the module docstring for positions at matching times (n, 3)."""
    p, p_true = np.asarray(p_est, float), np.asarray(p_true, float)
    rms = lambda e: float(np.sqrt(np.mean(np.sum(e ** 2, axis=1))))      # noqa: E731
    R, t, _ = umeyama(p, p_true)
    R4, t4 = align_position_yaw(p, p_true)
    return {"vio_ate_rmse_m": rms(p - p_true),
            "vio_ate_se3_rmse_m": rms(p @ R.T + t - p_true),
            "vio_ate_posyaw_rmse_m": rms(p @ R4.T + t4 - p_true)}


def evaluate(t_est, p_est, q_est, t_gt, p_gt, q_gt, rpe_delta_s=1.0) -> dict:
    """Errors of an estimate against ground truth at the estimate's times.

    `vio_ate_rmse_m`, `vio_ate_se3_rmse_m`, `vio_ate_posyaw_rmse_m`: the ATEs of the module
    docstring; `final_drift_m` and `final_drift_fraction` (of the distance travelled);
    `yaw_drift_deg` (final, unaligned); `rpe_trans_rmse_m` / `rpe_rot_rmse_deg` over
    `rpe_delta_s`."""
    p_true, R_true, inside = interpolate_poses(t_est, t_gt, p_gt, q_gt)
    t = np.asarray(t_est, float)[inside]
    p = np.asarray(p_est, float)[inside]
    R = quat_to_rotation(np.asarray(q_est, float)[inside]
                         / np.linalg.norm(np.asarray(q_est, float)[inside], axis=1, keepdims=True))
    if len(t) < 3:
        raise ValueError("fewer than 3 estimated poses inside the ground truth's time span")
    err = np.linalg.norm(p - p_true, axis=1)
    distance = float(np.sum(np.linalg.norm(np.diff(p_true, axis=0), axis=1)))
    dyaw = np.angle(np.exp(1j * (rotation_yaw(R) - rotation_yaw(R_true))))
    out = dict(poses=int(len(t)), duration_s=float(t[-1] - t[0]), distance_m=distance,
               **ate_rmse(p, p_true),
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
