"""Mahony's explicit complementary filter with gyro-bias correction (Mahony, Hamel, Pflimlin
2008, "Nonlinear complementary filters on the special orthogonal group", eq. 32), on the raw
IMU only: the attitude q_WB of the fallback, independent of the VIO.

With v = f_B / |f_B| the measured specific-force direction and v_hat = R_hat^T e_3 the one the
estimate predicts (e_3 = W's up):

    w_mes  = k(|f_B|) v x v_hat                           (the correction, body axes)
    b_dot  = -k_I w_mes,            |b_i| <= b_max       (gyro-bias estimate)
    q_dot  = 1/2 q (x) [0, gyro - b + k_P w_mes]          (integrated exactly per sample)

k(|f|) = clip(1 - | |f| - g | / ACCEL_BAND, 0, 1) drops the correction while the thrust is far
from hover (take-off, braking) and the bias learns only while the body turns slowly.

Why this works on a multirotor: the accelerometer reads thrust + drag over mass, never gravity
directly. In hover or steady flight (constant velocity, drag balancing the tilt) that sum is
m g up, so f_B = R^T [0, 0, g] and v is the true "up" in body axes: the filter converges to the
true roll and pitch. In accelerated flight f_B points along the thrust axis (plus rotor drag,
which is linear in the body velocity), so the filter is pulled toward "level body" until the
drag has caught up; that is why k_P is low (2 s time constant): a manoeuvre of a second or two
moves the estimate only a little, and the gyro carries the attitude through it.

Gains: the linearised tilt error e and bias error beta obey e_dot = -k_P e - beta,
beta_dot = k_I e: poles s^2 + k_P s + k_I. k_P = 1.0, k_I = 0.1 give poles 0.11 and 0.89 1/s:
a gyro-bias step b peaks the tilt error at about 0.83 b / k_P (1.4 deg for 0.03 rad/s) about
2.7 s after it, and the bias is learnt on 1/0.11 = 9 s (tests/estimation/fallback: 1.46 deg at
2.4 s, bias error below 5 mrad/s ~20 s after the step). b_max = 0.1 rad/s (6 deg/s) is above any
MEMS turn-on bias and the fault steps of the scenarios, and keeps a bias learnt in a long
manoeuvre from running away.

Yaw: nothing measures it here (no magnetometer): it starts at the given initial yaw and drifts
with the residual z-gyro bias (which the accelerometer makes observable only while tilted).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from vioquad_drake.core.port_types import GRAVITY
from vioquad_drake.core.rotations import quat_multiply, quat_to_rotation, rotation_to_quat


@dataclasses.dataclass(frozen=True)
class MahonyGains:
    kp: float = 1.0            # 1/s: accelerometer correction (tilt time constant 1 s)
    ki: float = 0.1            # 1/s^2: gyro-bias learning (bias time constant ~9 s)
    accel_band: float = 1.5    # m/s^2: correction weight 0 at | |f| - g | >= this (0.15 g)
    bias_max: float = 0.2      # rad/s per axis (a MEMS gyro bias can be 0.15: the rest test takes it)
    bias_rate_max: float = 1.0  # rad/s: no bias learning above this body rate


def integrate_gyro(q, omega_B, dt: float) -> np.ndarray:
    """q_WB advanced by a constant body rate over dt (exact for constant omega)."""
    angle = float(np.linalg.norm(omega_B)) * dt
    if angle < 1e-12:
        return np.asarray(q, dtype=float)
    axis = np.asarray(omega_B, dtype=float) / np.linalg.norm(omega_B)
    dq = np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * axis])
    q = quat_multiply(q, dq)
    return q / np.linalg.norm(q)


def accel_weight(accel_norm: float, band: float) -> float:
    """1 at |f| = g, falling linearly to 0 at | |f| - g | = band."""
    return min(max(1.0 - abs(accel_norm - GRAVITY) / band, 0.0), 1.0)


def _step_floats(q, b, gyro, accel, dt, kp, ki, band, bias_max, bias_rate_max):
    """mahony_step in plain floats: it runs per IMU sample in Python, where numpy's per-call
    overhead (cross, norm, a 3x3 from the quaternion) cost ten times the arithmetic. The
    quaternion algebra is that of core.rotations (tests check the two agree)."""
    w, x, y, z = q
    bx, by, bz = b
    gx, gy, gz = gyro
    ax, ay, az = accel
    ex = ey = ez = 0.0
    norm = math.sqrt(ax * ax + ay * ay + az * az)
    weight = accel_weight(norm, band) if norm > 1e-6 else 0.0
    if weight > 0.0:
        # v_hat = R^T e_3, the third row of R(q); correction = weight * (v x v_hat).
        hx, hy, hz = 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)
        vx, vy, vz = ax / norm, ay / norm, az / norm
        ex, ey, ez = (weight * (vy * hz - vz * hy), weight * (vz * hx - vx * hz),
                      weight * (vx * hy - vy * hx))
        if math.sqrt((gx - bx) ** 2 + (gy - by) ** 2 + (gz - bz) ** 2) < bias_rate_max:
            bx = min(max(bx - ki * ex * dt, -bias_max), bias_max)
            by = min(max(by - ki * ey * dt, -bias_max), bias_max)
            bz = min(max(bz - ki * ez * dt, -bias_max), bias_max)
    ox, oy, oz = gx - bx + kp * ex, gy - by + kp * ey, gz - bz + kp * ez
    rate = math.sqrt(ox * ox + oy * oy + oz * oz)
    if rate * dt > 1e-12:
        half = 0.5 * rate * dt
        c, s = math.cos(half), math.sin(half) / rate
        dw, dx, dy, dz = c, s * ox, s * oy, s * oz
        w, x, y, z = (w * dw - x * dx - y * dy - z * dz, w * dx + x * dw + y * dz - z * dy,
                      w * dy - x * dz + y * dw + z * dx, w * dz + x * dy - y * dx + z * dw)
    n = math.sqrt(w * w + x * x + y * y + z * z)
    return (w / n, x / n, y / n, z / n), (bx, by, bz)


def mahony_step(q, gyro_bias, gyro, accel, dt: float, kp: float = MahonyGains.kp,
                ki: float = MahonyGains.ki, accel_band: float = MahonyGains.accel_band,
                bias_max: float = MahonyGains.bias_max,
                bias_rate_max: float = MahonyGains.bias_rate_max):
    """One sample of the filter: (q_WB (4), gyro_bias (3)) after `gyro`, `accel` (body axes)
    held over dt. A non-finite sample leaves the estimate unchanged."""
    q = [float(v) for v in q]
    b = [float(v) for v in gyro_bias]
    gyro = [float(v) for v in gyro]
    accel = [float(v) for v in accel]
    if not (all(map(math.isfinite, gyro + accel)) and dt > 0):
        return np.array(q), np.array(b)
    q_new, b_new = _step_floats(q, b, gyro, accel, dt, kp, ki, accel_band, bias_max,
                                bias_rate_max)
    if not all(map(math.isfinite, q_new + b_new)):
        return np.array(q), np.array(b)
    return np.array(q_new), np.array(b_new)


def level_rotation(f_B, yaw: float) -> np.ndarray:
    """R_WB with Z-Y-X yaw `yaw` whose z axis is along the specific force f_B measured at rest
    (f_B = R_WB^T [0, 0, g])."""
    fx, fy, fz = np.asarray(f_B, dtype=float) / np.linalg.norm(f_B)
    roll, pitch = math.atan2(fy, fz), math.atan2(-fx, math.hypot(fy, fz))
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    Rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    Ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return Rz @ Ry @ Rx


def mahony_initial(accel_mean, gyro_mean, yaw: float, bias_max: float = MahonyGains.bias_max):
    """(q_WB, gyro_bias) at rest: roll and pitch from the mean specific force, yaw given, the
    bias the mean rate (the body is still)."""
    q = rotation_to_quat(level_rotation(accel_mean, yaw))[0]
    return q, np.clip(np.asarray(gyro_mean, dtype=float), -bias_max, bias_max)


def tilt_angle(q) -> float:
    """Angle between the body z axis and W's up, rad."""
    return float(math.acos(float(np.clip(quat_to_rotation(q)[2, 2], -1.0, 1.0))))
