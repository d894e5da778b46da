"""What the VIO initialises from before its smoother starts: the image motion the rest test
asks about, and, where the data never rests, an initialisation in motion.

In motion (the stereo-inertial alignment of VINS-Mono / ORB-SLAM3, with stereo giving the
scale): the first keyframes' camera poses come from vision alone (the front end's PnP between
consecutive keyframes, metric through the stereo depth), chained in the first keyframe's camera
frame C0. Between keyframes the IMU is preintegrated (here in numpy, midpoint rule, accelerometer
bias taken as zero: the smoother estimates it). Then
1. the gyro bias: the rotation vision measures between keyframes i, j against the gyro's
   Delta R_ij(b_g); Gauss-Newton on the sum of |Log(Delta R_ij(b_g)^T R_i^T R_j)|^2;
2. gravity and the velocities, linear: for each pair
       p_j = p_i + v_i dt + 1/2 g dt^2 + R_i Delta p_ij,    v_j = v_i + g dt + R_i Delta v_ij
   in C0 (unknowns g and every v_k); then |g| fixed to its known value and the velocities
   solved again.
The result is refused when |g| comes out more than `gravity_tolerance` off (vision and IMU
disagree: a bad track set, or too little motion to tell g from acceleration).
"""

from __future__ import annotations

import collections
import dataclasses

import numpy as np

from vioquad_drake.core.port_types import GRAVITY
from vioquad_drake.core.rotations import rot_exp


def so3_log(R) -> np.ndarray:
    """log of a rotation as a rotation vector, accurate to the smallest angles (core.rotations'
    rot_log, OpenCV's, returns zero below ~1e-5 rad: the gyro-bias fit differentiates
    residuals of that size)."""
    cos = np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)
    theta = float(np.arccos(cos))
    v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if theta < 1e-7:
        return 0.5 * v
    return theta / (2.0 * np.sin(theta)) * v


class ImageMotion:
    """Median displacement of the tracks over the rest window: the newest frame against the
    oldest one still inside the window, on the tracks both hold."""

    def __init__(self, duration_s: float, min_tracks: int = 15):
        self.duration_s, self.min_tracks = float(duration_s), int(min_tracks)
        self._frames = collections.deque()          # (t, ids, uv)

    def add(self, t: float, ids, uv):
        self._frames.append((float(t), np.asarray(ids), np.asarray(uv, float)))
        while len(self._frames) > 1 and self._frames[1][0] <= t - self.duration_s + 1e-9:
            self._frames.popleft()

    def clear(self):
        self._frames.clear()

    def motion_px(self) -> float:
        """inf until the frames span half the window, or when too few tracks survived it
        (tracks lost over the window: motion, or a scene not to trust)."""
        if len(self._frames) < 2:
            return np.inf
        (t0, ids0, uv0), (t1, ids1, uv1) = self._frames[0], self._frames[-1]
        if t1 - t0 < 0.5 * self.duration_s:
            return np.inf
        common, i0, i1 = np.intersect1d(ids0, ids1, return_indices=True)
        if len(common) < self.min_tracks:
            return np.inf
        return float(np.median(np.linalg.norm(uv1[i1] - uv0[i0], axis=1)))


@dataclasses.dataclass(frozen=True)
class Preintegrated:
    dt: float
    dR: np.ndarray
    dv: np.ndarray
    dp: np.ndarray


def preintegrate(t, accel, gyro, t0: float, t1: float, gyro_bias) -> Preintegrated:
    """Delta R, v, p of the IMU frame from t0 to t1 (samples at t, held linearly between
    them), specific force and rates with the gyro bias removed, no gravity."""
    t, accel, gyro = np.asarray(t, float), np.asarray(accel, float), np.asarray(gyro, float)
    grid = np.concatenate([[t0], t[(t > t0) & (t < t1)], [t1]])
    dR, dv, dp = np.eye(3), np.zeros(3), np.zeros(3)
    for a, b in zip(grid[:-1], grid[1:]):
        h = b - a
        if h <= 0:
            continue
        mid = 0.5 * (a + b)
        w = np.array([np.interp(mid, t, gyro[:, k]) for k in range(3)]) - gyro_bias
        f = np.array([np.interp(mid, t, accel[:, k]) for k in range(3)])
        R_mid = dR @ rot_exp(0.5 * h * w)
        acc = R_mid @ f
        dp = dp + dv * h + 0.5 * acc * h * h
        dv = dv + acc * h
        dR = dR @ rot_exp(h * w)
    return Preintegrated(float(t1 - t0), dR, dv, dp)


def estimate_gyro_bias(imu, times, R_C0_I, bias0=np.zeros(3), iterations: int = 3):
    """The gyro bias that makes the gyro's keyframe-to-keyframe rotations match vision's
    (R_C0_I: the IMU's attitude at each keyframe time, from vision). Gauss-Newton with a
    numerical Jacobian (3 unknowns, a handful of keyframes)."""
    t, accel, gyro = imu
    b = np.asarray(bias0, float).copy()

    def residuals(b):
        r = []
        for i in range(len(times) - 1):
            dR = preintegrate(t, accel, gyro, times[i], times[i + 1], b).dR
            r.append(so3_log(dR.T @ R_C0_I[i].T @ R_C0_I[i + 1]))
        return np.concatenate(r)
    for _ in range(iterations):
        r0 = residuals(b)
        J = np.column_stack([(residuals(b + e) - r0) / 1e-5 for e in 1e-5 * np.eye(3)])
        step = np.linalg.lstsq(J, -r0, rcond=None)[0]
        b = b + step
        if np.linalg.norm(step) < 1e-7:
            break
    return b


def solve_gravity_velocity(times, R_C0_I, p_C0_I, pre: list, gravity: float = GRAVITY):
    """(g in C0, velocities (n, 3) in C0, |g| before it was fixed) from the linear system in
    the module docstring."""
    n = len(times)
    rows, rhs = [], []
    for i, d in enumerate(pre):
        j = i + 1
        Rp, Rv = R_C0_I[i] @ d.dp, R_C0_I[i] @ d.dv
        A = np.zeros((6, 3 * n + 3))
        A[0:3, 3 * i:3 * i + 3] = d.dt * np.eye(3)            # position: v_i dt + g dt^2 / 2
        A[0:3, 3 * n:] = 0.5 * d.dt ** 2 * np.eye(3)
        A[3:6, 3 * i:3 * i + 3] = -np.eye(3)                  # velocity: v_j - v_i - g dt
        A[3:6, 3 * j:3 * j + 3] = np.eye(3)
        A[3:6, 3 * n:] = -d.dt * np.eye(3)
        rows.append(A)
        rhs.append(np.concatenate([p_C0_I[j] - p_C0_I[i] - Rp, Rv]))
    A, y = np.vstack(rows), np.concatenate(rhs)
    x = np.linalg.lstsq(A, y, rcond=None)[0]
    g = x[3 * n:]
    g_norm = float(np.linalg.norm(g))
    g = g / max(g_norm, 1e-9) * gravity
    # |g| known: the velocities again, with g moved to the right-hand side
    x_v = np.linalg.lstsq(A[:, :3 * n], y - A[:, 3 * n:] @ g, rcond=None)[0]
    return g, x_v.reshape(n, 3), g_norm


def gravity_aligning_rotation(g_C0) -> np.ndarray:
    """A rotation R_W'C0 taking the measured gravity to -z (its yaw arbitrary)."""
    u = -np.asarray(g_C0, float) / np.linalg.norm(g_C0)
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(u, z)
    s, c = np.linalg.norm(axis), float(np.dot(u, z))
    if s < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    return rot_exp(axis / s * np.arctan2(s, c))


@dataclasses.dataclass(frozen=True)
class MotionInit:
    t: float                     # the newest keyframe's time: the smoother starts there
    R_WI: np.ndarray
    p_WI: np.ndarray
    v_WI: np.ndarray
    gyro_bias: np.ndarray
    gravity_norm: float          # |g| of the unconstrained solve


def initialise_in_motion(imu, times, T_C0_L: list, T_IL, place_body, gravity_tolerance=0.1):
    """The state at the newest keyframe from keyframe poses of the left camera in C0
    (T_C0_L, 4x4 each) and the IMU (t, accel, gyro) covering them, or None when vision and the
    IMU do not agree. `place_body(R_W'I) -> (R_WW', p_WI)` sets W's yaw and origin (the
    caller's initial pose)."""
    T_LI = np.linalg.inv(T_IL)
    T_C0_I = [T @ T_LI for T in T_C0_L]
    R = [T[:3, :3] for T in T_C0_I]
    p = [T[:3, 3] for T in T_C0_I]
    t, accel, gyro = imu
    b_g = estimate_gyro_bias(imu, times, R)
    pre = [preintegrate(t, accel, gyro, a, b, b_g) for a, b in zip(times[:-1], times[1:])]
    g, v, g_norm = solve_gravity_velocity(times, R, p, pre)
    if abs(g_norm - GRAVITY) > gravity_tolerance * GRAVITY:
        return None
    R_Wp = gravity_aligning_rotation(g)                        # W' from C0, gravity along -z
    R_WWp, p_WI = place_body(R_Wp @ R[-1])
    R_WC0 = R_WWp @ R_Wp
    return MotionInit(t=float(times[-1]), R_WI=R_WC0 @ R[-1], p_WI=np.asarray(p_WI, float),
                      v_WI=R_WC0 @ v[-1], gyro_bias=b_g, gravity_norm=g_norm)
