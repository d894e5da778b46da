"""Rotations and quaternions of the project, in one place.

Quaternions are Hamilton [w, x, y, z]; q_AB (and R_AB = R(q_AB)) maps B coordinates to A
coordinates, so R(q_WB) takes body vectors to the world. Yaw is the Z-Y-X (yaw-pitch-roll) yaw.

Two kinds of helper:
- vectorised numpy (`quat_to_rotation`, `quat_multiply`, `rotation_to_quat`, ...): they run per
  sample inside the MPC's iterations, the flatness reference and over whole flight logs, where
  building a Drake object (or scipy's Rotation) per sample costs more than the maths;
- Drake-backed (`unit_quaternion`, `rotation_matrix`, `quat_from_rotation_matrix`): one attitude at
  a time (MAVLink messages, pose interpolation), where Drake's checks are worth their cost.
SO(3) exp/log are OpenCV's Rodrigues (as the pose solver that feeds them).
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RotationMatrix

# ---- vectorised numpy (hot paths) ---------------------------------------------------------

def quat_rotation_rows(w: float, x: float, y: float, z: float) -> tuple:
    """R(q) of one unit quaternion as three row tuples of plain floats (the 500 Hz rate loop
    and the drag use it without numpy)."""
    return ((1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
            (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
            (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)))


def quat_to_rotation(q) -> np.ndarray:
    """R(q) for unit quaternions [w, x, y, z] (..., 4) -> (..., 3, 3), body to world."""
    q = np.asarray(q, dtype=float)
    if q.ndim == 1:         # one quaternion: plain floats
        return np.array(quat_rotation_rows(*q.tolist()))
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    R = np.empty(q.shape[:-1] + (3, 3))
    R[..., 0, 0] = 1 - 2 * (y * y + z * z)
    R[..., 0, 1] = 2 * (x * y - w * z)
    R[..., 0, 2] = 2 * (x * z + w * y)
    R[..., 1, 0] = 2 * (x * y + w * z)
    R[..., 1, 1] = 1 - 2 * (x * x + z * z)
    R[..., 1, 2] = 2 * (y * z - w * x)
    R[..., 2, 0] = 2 * (x * z - w * y)
    R[..., 2, 1] = 2 * (y * z + w * x)
    R[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def cross(a, b) -> np.ndarray:
    """a x b over (..., 3) by components (np.cross costs ~60 us a call; the controllers, the
    flatness map and the drag call this at their rates)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def quat_multiply(p, q) -> np.ndarray:
    """Hamilton product p (x) q, vectorised over leading dimensions (written out by component:
    it sits in the MPC's innermost loop, where np.cross's overhead dominated)."""
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    pw, px, py, pz = p[..., 0], p[..., 1], p[..., 2], p[..., 3]
    qw, qx, qy, qz = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack([pw * qw - px * qx - py * qy - pz * qz,
                     pw * qx + px * qw + py * qz - pz * qy,
                     pw * qy - px * qz + py * qw + pz * qx,
                     pw * qz + px * qy - py * qx + pz * qw], axis=-1)


def _one_rotation_to_quat(m) -> np.ndarray:
    """rotation_to_quat's branches for one matrix (nested lists) in plain floats: at n = 1 the
    vectorised form's numpy calls cost 30 times more (the VIO's output at the IMU rate, every
    reference sample)."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = m
    squares = (1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22,
               1 - m00 - m11 + m22)
    b = max(range(4), key=squares.__getitem__)
    s = 2.0 * math.sqrt(max(squares[b], 1e-300))
    d21, d02, d10 = m21 - m12, m02 - m20, m10 - m01
    s01, s02, s12 = m01 + m10, m02 + m20, m12 + m21
    q = ((s / 4, d21 / s, d02 / s, d10 / s), (d21 / s, s / 4, s01 / s, s02 / s),
         (d02 / s, s01 / s, s / 4, s12 / s), (d10 / s, s02 / s, s12 / s, s / 4))[b]
    scale = (-1.0 if q[0] < 0 else 1.0) / math.sqrt(sum(v * v for v in q))
    return np.array(q) * scale


def rotation_to_quat(R) -> np.ndarray:
    """(n, 3, 3) -> (n, 4) [w, x, y, z] with w >= 0 (Shepperd's method: the largest of the four
    squared components picks the stable branch), vectorised in numpy: scipy's Rotation per
    call cost more than the rest of a reference sample."""
    R = np.asarray(R, dtype=float).reshape(-1, 3, 3)
    if len(R) == 1:
        return _one_rotation_to_quat(R[0].tolist())[None, :]
    m00, m11, m22 = R[:, 0, 0], R[:, 1, 1], R[:, 2, 2]
    trace = m00 + m11 + m22
    squares = np.stack([1 + trace, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22,
                        1 - m00 - m11 + m22], axis=1)
    branch = np.argmax(squares, axis=1)
    q = np.empty((len(R), 4))
    s = 2.0 * np.sqrt(np.maximum(squares[np.arange(len(R)), branch], 1e-300))
    d21, d02, d10 = R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]
    s01, s02, s12 = R[:, 0, 1] + R[:, 1, 0], R[:, 0, 2] + R[:, 2, 0], R[:, 1, 2] + R[:, 2, 1]
    columns = {0: (s / 4, d21 / s, d02 / s, d10 / s),
               1: (d21 / s, s / 4, s01 / s, s02 / s),
               2: (d02 / s, s01 / s, s / 4, s12 / s),
               3: (d10 / s, s02 / s, s12 / s, s / 4)}
    for b, values in columns.items():
        rows = branch == b
        if np.any(rows):
            q[rows] = np.stack([v[rows] for v in values], axis=1)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[q[:, 0] < 0] *= -1
    return q


def yaw_to_quat(yaw: float) -> np.ndarray:
    """The level attitude with heading `yaw` (rotation about world z)."""
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


def quat_to_yaw(q) -> float:
    """Z-Y-X yaw of q_WB [w, x, y, z]."""
    w, x, y, z = q
    return float(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


def rotation_yaw(R) -> np.ndarray:
    """Z-Y-X yaw of rotation matrices (..., 3, 3) -> (...)."""
    R = np.asarray(R)
    return np.arctan2(R[..., 1, 0], R[..., 0, 0])


def aligned_reference_quaternions(q, q_ref) -> np.ndarray:
    """q_ref with each row's sign flipped to the side of q (q and -q are one rotation)."""
    sign = np.where(np.sum(q * q_ref, axis=-1) < 0.0, -1.0, 1.0)
    return q_ref * sign[..., None]


def continuous_quaternions(q) -> np.ndarray:
    """A sequence (n, 4) with signs flipped so that neighbours lie on the same side: the
    flatness output keeps w >= 0, which jumps where the yaw passes pi."""
    q = np.asarray(q, dtype=float)
    flips = np.where(np.sum(q[1:] * q[:-1], axis=-1) < 0.0, -1.0, 1.0)
    return q * np.concatenate([[1.0], np.cumprod(flips)])[:, None]


def skew(v) -> np.ndarray:
    """[v]x: skew(v) @ u = v x u."""
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def so3_left_jacobian(phi) -> np.ndarray:
    """J_l(phi): exp(phi + d) = exp(J_l(phi) d) exp(phi) to first order."""
    phi = np.asarray(phi, dtype=float).reshape(3)
    theta = float(np.linalg.norm(phi))
    S = skew(phi)
    if theta < 1e-8:
        return np.eye(3) + 0.5 * S
    return (np.eye(3) + (1.0 - math.cos(theta)) / theta**2 * S
            + (theta - math.sin(theta)) / theta**3 * S @ S)


def nearest_rotation(R) -> np.ndarray:
    """The rotation matrix closest (Frobenius) to a 3x3 matrix that drifted off SO(3)."""
    u, _, vt = np.linalg.svd(R)
    R = u @ vt
    return R if np.linalg.det(R) > 0 else u @ np.diag([1.0, 1.0, -1.0]) @ vt


def rot_exp(w) -> np.ndarray:
    """exp([w]x): rotation vector (3,) -> rotation matrix."""
    import cv2  # here: the rest of core does not need OpenCV at import
    return cv2.Rodrigues(np.asarray(w, dtype=float).reshape(3, 1))[0]


def rot_log(R) -> np.ndarray:
    """log of a rotation matrix as a rotation vector (3,); OpenCV returns zero for rotations
    below about 1e-5 rad."""
    import cv2
    return cv2.Rodrigues(np.asarray(R, dtype=float))[0].reshape(3)


# ---- Drake-backed (one attitude at a time) ------------------------------------------------

def unit_quaternion(q) -> Quaternion:
    """Drake's Quaternion of [w, x, y, z] scaled to unit norm; ValueError when q has none."""
    q = np.asarray(q, dtype=float)
    norm = np.linalg.norm(q)
    if not np.isfinite(norm) or norm < 1e-9:
        raise ValueError(f"quaternion {q} has no attitude (norm {norm})")
    return Quaternion(q / norm)


def rotation_matrix(q) -> RotationMatrix:
    """Drake's RotationMatrix of a quaternion [w, x, y, z] of any non-zero norm."""
    return RotationMatrix(unit_quaternion(q))


def quat_from_rotation_matrix(R) -> np.ndarray:
    """[w, x, y, z] with w >= 0 (one sign) of a rotation (a 3x3 array or a RotationMatrix)."""
    q = (R if isinstance(R, RotationMatrix) else RotationMatrix(R)).ToQuaternion()
    out = np.array([q.w(), q.x(), q.y(), q.z()])
    return out if out[0] >= 0 else -out
