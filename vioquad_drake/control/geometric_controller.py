"""Geometric tracking controller on SE(3) (Lee, Leok and McClamroch 2010; Mellinger and Kumar
2011), producing `control` [tau, omega_B] for the rate loop: the take-off controller and the
baseline that PAMPC must beat.

  F = a_d - Kp e_p - Kv e_v - Ki int(e_p) + g e_z   (tilt-limited)
  tau = F . z_B,   R_d from (F / |F|, psi_d),   omega = R^T R_d omega_d - K_R e_R
with e_R = vee(R_d^T R - R^T R_d) / 2.
"""

import dataclasses
import time

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

from vioquad_drake.core.diagnostics import RunDiagnostics
from vioquad_drake.core.flatness import attitude_from_thrust
from vioquad_drake.core.port_types import (CONTROL_SIZE, GRAVITY, GRAVITY_W, STATE_SIZE,
                                           hover_control)
from vioquad_drake.core.references import HoverReference
from vioquad_drake.core.rotations import quat_to_rotation, quat_to_yaw


@dataclasses.dataclass
class GeometricGains:
    kp: np.ndarray
    kv: np.ndarray
    ki: np.ndarray
    k_attitude: np.ndarray
    integrator_limit: float
    integrator_radius: float
    integrator_speed: float
    max_tilt: float
    tau_min: float
    tau_max: float
    omega_max: np.ndarray

    @classmethod
    def from_config(cls, config, tau_max: float) -> "GeometricGains":
        return cls(kp=np.asarray(config.kp), kv=np.asarray(config.kv), ki=np.asarray(config.ki),
                   k_attitude=np.asarray(config.k_attitude),
                   integrator_limit=config.integrator_limit,
                   integrator_radius=config.integrator_radius,
                   integrator_speed=config.integrator_speed, max_tilt=config.max_tilt,
                   tau_min=config.tau_min, tau_max=tau_max,
                   omega_max=np.array([config.omega_xy_max, config.omega_xy_max,
                                       config.omega_z_max]))


def _vee(S):
    return np.array([S[2, 1], S[0, 2], S[1, 0]])


def _limit_tilt(F, max_tilt: float):
    """Gravity added, thrust never pointed down, tilt limited: (F, whether it was limited)."""
    F = F.copy()
    F[2] = max(F[2] + GRAVITY, 0.1 * GRAVITY)     # never ask to point the thrust down
    horizontal = np.linalg.norm(F[:2])
    max_horizontal = F[2] * np.tan(max_tilt)
    if horizontal > max_horizontal:
        F[:2] *= max_horizontal / horizontal
        return F, True
    return F, False


def geometric_control(state, x_d, u_d, a_d, integral, gains: GeometricGains, dt: float):
    """One control step: returns (control (4), new integral (3)). Pure."""
    p, v = state[0:3], state[3:6]
    R = quat_to_rotation(state[6:10] / np.linalg.norm(state[6:10]))
    e_p = p - x_d[0:3]
    e_v = v - x_d[3:6]
    # Integrate at any position error (a steady wind holds it off zero for as long as it
    # blows), clipped to integrator_radius, while the velocity error is small: a transient
    # (moving towards the reference) would wind it up, a vehicle held off in a wind does not move.
    previous = integral
    steady = np.abs(e_v) < gains.integrator_speed
    step = np.clip(e_p, -gains.integrator_radius, gains.integrator_radius)
    integral = np.clip(integral + np.where(steady, step, 0.0) * dt,
                       -gains.integrator_limit, gains.integrator_limit)
    F = a_d - gains.kp * e_p - gains.kv * e_v - gains.ki * integral
    F, saturated = _limit_tilt(F, gains.max_tilt)
    if saturated:
        # Anti-windup: at the tilt limit the integral cannot act; hold it.
        integral = previous
        F = a_d - gains.kp * e_p - gains.kv * e_v - gains.ki * integral
        F, _ = _limit_tilt(F, gains.max_tilt)
    z_des = F / np.linalg.norm(F)
    R_d_ref = quat_to_rotation(x_d[6:10] / np.linalg.norm(x_d[6:10]))
    R_des = attitude_from_thrust(z_des[None, :], np.array([quat_to_yaw(x_d[6:10])]))[0][0]
    tau = float(np.clip(F @ R[:, 2], gains.tau_min, gains.tau_max))
    e_R = 0.5 * _vee(R_des.T @ R - R.T @ R_des)
    # Feedforward rates are those of the reference attitude, carried into the body frame.
    omega_ff = R.T @ R_d_ref @ u_d[1:4]
    omega = np.clip(omega_ff - gains.k_attitude * e_R, -gains.omega_max, gains.omega_max)
    return np.concatenate([[tau], omega]), integral


class GeometricController(LeafSystem):
    """Inputs `state_estimate` (13), `reference` (Reference); output `control` (4). The wall
    time of each step goes to `diagnostics` (`step_s`, seconds)."""

    def __init__(self, config, tau_max: float, diagnostics: RunDiagnostics | None = None):
        super().__init__()
        self.diagnostics = diagnostics if diagnostics is not None else RunDiagnostics()
        self._gains = GeometricGains.from_config(config, tau_max)
        self._dt = 1.0 / config.rate_hz
        self._state_in = self.DeclareVectorInputPort("state_estimate", STATE_SIZE)
        self._reference_in = self.DeclareAbstractInputPort(
            "reference", AbstractValue.Make(HoverReference([0.0, 0.0, 0.0])))
        # [integral of position error (3), held control (4)]
        self._state = self.DeclareDiscreteState(
            BasicVector(np.concatenate([np.zeros(3), hover_control()])))
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=self._dt, offset_sec=0.0,
                                                update=self._update)
        self.DeclareVectorOutputPort(
            "control", CONTROL_SIZE,
            lambda context, out: out.SetFromVector(
                context.get_discrete_state(self._state).get_value()[3:7]),
            prerequisites_of_calc={self.xd_ticket()})

    def _update(self, context, discrete_state):
        start = time.perf_counter()
        s = context.get_discrete_state(self._state).get_value()
        state = self._state_in.Eval(context)
        reference = self._reference_in.Eval(context)
        t = context.get_time()
        x_d, u_d = reference.sample(t)
        a_d = GRAVITY_W + quat_to_rotation(x_d[6:10])[:, 2] * u_d[0]
        if np.all(np.isfinite(state)):
            u, integral = geometric_control(state, x_d, u_d, a_d, s[0:3], self._gains, self._dt)
        else:
            u, integral = hover_control(), s[0:3]   # a dead estimate: hold hover thrust, level
        discrete_state.get_mutable_vector(self._state).SetFromVector(
            np.concatenate([integral, u]))
        self.diagnostics.record(self, "step_s", time.perf_counter() - start)
