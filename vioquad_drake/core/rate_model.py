"""The 10-state quadrotor model (2.1): x = [r, v, q_WB], u = [tau, omega_B].

  r' = v,  v' = g_W + R(q_WB) [0, 0, tau],  q' = 1/2 q (x) [0, omega_B]

Pure, vectorised functions (dynamics, analytic Jacobians, RK4) that the MPC reuses and that
`vehicle.quadrotor_rate_model.QuadrotorRateModel` integrates. Quaternions are Hamilton
[w, x, y, z]; R(q) maps body vectors to world (the thesis's printed Rot(q) (2.2) is its transpose).
"""

from __future__ import annotations

import numpy as np

from vioquad_drake.core.port_types import CONTROL_SIZE, GRAVITY, MODEL_STATE_SIZE
from vioquad_drake.core.rotations import quat_multiply


def quat_omega_matrix(q) -> np.ndarray:
    """Xi(q) with q (x) [0, omega] = Xi(q) omega: (..., 4) -> (..., 4, 3)."""
    q = np.asarray(q, dtype=float)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    Xi = np.empty(q.shape[:-1] + (4, 3))
    Xi[..., 0, :] = np.stack([-x, -y, -z], axis=-1)
    Xi[..., 1, :] = np.stack([w, -z, y], axis=-1)
    Xi[..., 2, :] = np.stack([z, w, -x], axis=-1)
    Xi[..., 3, :] = np.stack([-y, x, w], axis=-1)
    return Xi


def lambda_matrix(omega) -> np.ndarray:
    """Lambda(omega) of (2.1): q (x) [0, omega] = Lambda(omega) q. (..., 3) -> (..., 4, 4)."""
    omega = np.asarray(omega, dtype=float)
    wx, wy, wz = omega[..., 0], omega[..., 1], omega[..., 2]
    zero = np.zeros_like(wx)
    rows = [
        np.stack([zero, -wx, -wy, -wz], axis=-1),
        np.stack([wx, zero, wz, -wy], axis=-1),
        np.stack([wy, -wz, zero, wx], axis=-1),
        np.stack([wz, wy, -wx, zero], axis=-1),
    ]
    return np.stack(rows, axis=-2)


def rate_model_dynamics(x, u, gravity: float = GRAVITY) -> np.ndarray:
    """f(x, u) of (2.1), vectorised: x (..., 10), u (..., 4) -> x' (..., 10)."""
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    q = x[..., 6:10]
    w, qx, qy, qz = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    tau = u[..., 0]
    xdot = np.empty(np.broadcast_shapes(x.shape, u.shape[:-1] + (MODEL_STATE_SIZE,)))
    xdot[..., 0:3] = x[..., 3:6]
    # Third column of R(q) times tau: the thrust direction in W.
    xdot[..., 3] = 2 * (qx * qz + w * qy) * tau
    xdot[..., 4] = 2 * (qy * qz - w * qx) * tau
    xdot[..., 5] = (1 - 2 * (qx * qx + qy * qy)) * tau - gravity
    xdot[..., 6:10] = 0.5 * quat_multiply(q, np.concatenate(
        [np.zeros(u.shape[:-1] + (1,)), u[..., 1:4]], axis=-1))
    return xdot


def rate_model_jacobians(x, u):
    """Analytic A = df/dx (..., 10, 10) and B = df/du (..., 10, 4)."""
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    lead = np.broadcast_shapes(x.shape[:-1], u.shape[:-1])
    q = np.broadcast_to(x[..., 6:10], lead + (4,))
    w, qx, qy, qz = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    tau = np.broadcast_to(u[..., 0], lead)
    A = np.zeros(lead + (MODEL_STATE_SIZE, MODEL_STATE_SIZE))
    A[..., 0, 3] = A[..., 1, 4] = A[..., 2, 5] = 1.0
    # d(R(q) e3 tau)/dq, columns w, x, y, z.
    A[..., 3, 6:10] = 2 * tau[..., None] * np.stack([qy, qz, w, qx], axis=-1)
    A[..., 4, 6:10] = 2 * tau[..., None] * np.stack([-qx, -w, qz, qy], axis=-1)
    A[..., 5, 6:10] = 2 * tau[..., None] * np.stack(
        [np.zeros_like(w), -2 * qx, -2 * qy, np.zeros_like(w)], axis=-1)
    A[..., 6:10, 6:10] = 0.5 * lambda_matrix(np.broadcast_to(u[..., 1:4], lead + (3,)))
    B = np.zeros(lead + (MODEL_STATE_SIZE, CONTROL_SIZE))
    B[..., 3, 0] = 2 * (qx * qz + w * qy)
    B[..., 4, 0] = 2 * (qy * qz - w * qx)
    B[..., 5, 0] = 1 - 2 * (qx * qx + qy * qy)
    B[..., 6:10, 1:4] = 0.5 * quat_omega_matrix(q)
    return A, B


def rk4_step(x, u, dt: float, gravity: float = GRAVITY) -> np.ndarray:
    """One RK4 step of (2.1) with u held over dt (vectorised)."""
    k1 = rate_model_dynamics(x, u, gravity)
    k2 = rate_model_dynamics(x + 0.5 * dt * k1, u, gravity)
    k3 = rate_model_dynamics(x + 0.5 * dt * k2, u, gravity)
    k4 = rate_model_dynamics(x + dt * k3, u, gravity)
    return x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
