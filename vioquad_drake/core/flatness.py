"""Differential flatness of the rate model: flat outputs (r, psi and derivatives) to (4.18).

Vectorised over samples. The body axes follow Faessler, Franchi and Scaramuzza (2018):
x_B = (y_C x z_B) / |y_C x z_B| with y_C = [-sin psi, cos psi, 0], so psi is exactly the
Z-Y-X (yaw-pitch-roll) yaw of R_WB, and the body rates are exact, not small-angle:

  omega_x = -y_B . j / tau,  omega_y = x_B . j / tau,
  omega_z = (psi' x_C . x_B + omega_y y_C . z_B) / |y_C x z_B|.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from vioquad_drake.core.port_types import GRAVITY
from vioquad_drake.core.rotations import cross, rotation_to_quat

_EPS = 1e-9


@dataclasses.dataclass
class FlatState:
    r: np.ndarray        # (n, 3)
    v: np.ndarray        # (n, 3)
    q: np.ndarray        # (n, 4) q_WB, Hamilton [w, x, y, z], w >= 0
    omega: np.ndarray    # (n, 3) body rates, FLU
    tau: np.ndarray      # (n,) mass-normalised thrust
    R: np.ndarray        # (n, 3, 3) R_WB

    def model_state(self) -> np.ndarray:
        return np.hstack([self.r, self.v, self.q])

    def control(self) -> np.ndarray:
        return np.hstack([self.tau[:, None], self.omega])


def attitude_from_thrust(z_b, yaw):
    """R_WB with body z along z_b (n, 3) and Z-Y-X yaw `yaw` (n,); also x_C, y_C, |y_C x z_B|."""
    c, s = np.cos(yaw), np.sin(yaw)
    zeros = np.zeros_like(yaw)
    x_c = np.stack([c, s, zeros], axis=-1)
    y_c = np.stack([-s, c, zeros], axis=-1)
    x_b_raw = cross(y_c, z_b)
    norm = np.maximum(np.linalg.norm(x_b_raw, axis=-1), _EPS)
    x_b = x_b_raw / norm[..., None]
    y_b = cross(z_b, x_b)
    return np.stack([x_b, y_b, z_b], axis=-1), x_c, y_c, norm


def flat_to_state(pos, vel, acc, jerk, yaw, yaw_rate, gravity: float = GRAVITY) -> FlatState:
    """Flat outputs to state, attitude, body rates and thrust (arrays (n, 3) and (n,))."""
    pos = np.atleast_2d(np.asarray(pos, dtype=float))
    vel = np.atleast_2d(np.asarray(vel, dtype=float))
    acc = np.atleast_2d(np.asarray(acc, dtype=float))
    jerk = np.atleast_2d(np.asarray(jerk, dtype=float))
    yaw = np.atleast_1d(np.asarray(yaw, dtype=float))
    yaw_rate = np.atleast_1d(np.asarray(yaw_rate, dtype=float))
    thrust = acc + np.array([0.0, 0.0, gravity])
    tau = np.linalg.norm(thrust, axis=1)
    z_b = thrust / np.maximum(tau, _EPS)[:, None]
    R, x_c, y_c, norm = attitude_from_thrust(z_b, yaw)
    x_b, y_b = R[:, :, 0], R[:, :, 1]
    safe_tau = np.maximum(tau, _EPS)
    omega_x = -np.sum(y_b * jerk, axis=1) / safe_tau
    omega_y = np.sum(x_b * jerk, axis=1) / safe_tau
    omega_z = (yaw_rate * np.sum(x_c * x_b, axis=1)
               + omega_y * np.sum(y_c * z_b, axis=1)) / norm
    return FlatState(r=pos, v=vel, q=rotation_to_quat(R),
                     omega=np.stack([omega_x, omega_y, omega_z], axis=1), tau=tau, R=R)
