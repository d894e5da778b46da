"""PX4-like body-rate controller and mixer: `control` [tau, omega_B] -> four rotor thrusts.

PID on the body-rate error (derivative on the measurement, low-pass filtered, clamped
integral), torque = J alpha + omega x J omega, then a mixer with PX4's priorities when a
rotor saturates: roll and pitch first, then collective thrust, then yaw.
"""

import dataclasses
import math

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from vioquad_drake.core.port_types import CONTROL_SIZE, VEHICLE_COMMAND_SIZE
from vioquad_drake.core.rotations import quat_rotation_rows


def allocation_matrix(rotor_xy, moment_ratio: float, spin) -> np.ndarray:
    """Maps rotor thrusts (N) to [total thrust, tau_x, tau_y, tau_z] on the body (FLU)."""
    rotor_xy = np.asarray(rotor_xy, dtype=float)
    return np.vstack([np.ones(len(rotor_xy)), rotor_xy[:, 1], -rotor_xy[:, 0],
                      moment_ratio * np.asarray(spin, dtype=float)])


def mix(total_thrust: float, torque, allocation_inverse, max_thrust: float) -> np.ndarray:
    """Rotor thrusts in [0, max_thrust] for a wrench, desaturated roll/pitch > thrust > yaw.
    `allocation_inverse`: the (n, 4) inverse of `allocation_matrix`, or its rows as lists.
    Plain floats: it runs at 500 Hz, where numpy's per-call cost was most of its time."""
    rows = (allocation_inverse.tolist() if isinstance(allocation_inverse, np.ndarray)
            else allocation_inverse)
    tx, ty, tz = float(torque[0]), float(torque[1]), float(torque[2])
    f_rp = [r[1] * tx + r[2] * ty for r in rows]
    f_yaw = [r[3] * tz for r in rows]
    spread = max(f_rp) - min(f_rp)
    if spread > max_thrust:
        f_rp = [f * (max_thrust / spread) for f in f_rp]
    # Collective per rotor, shifted so that roll/pitch fit in [0, max_thrust].
    collective = min(max(total_thrust / len(f_rp), -min(f_rp)), max_thrust - max(f_rp))
    base = [collective + f for f in f_rp]
    # The largest share k in [0, 1] of the yaw demand that keeps every rotor in range.
    k = 1.0
    for b, y in zip(base, f_yaw):
        if y > 1e-12:
            k = min(k, (max_thrust - b) / y)
        elif y < -1e-12:
            k = min(k, -b / y)
    k = max(k, 0.0)
    return np.array([min(max(b + k * y, 0.0), max_thrust) for b, y in zip(base, f_yaw)])


@dataclasses.dataclass(frozen=True)
class RateLoop:
    """The rate loop's constants, as plain floats and lists (`rate_loop_step` runs at 500 Hz)."""
    J: list                  # 3 x 3 inertia, kg m^2
    kp: tuple
    ki: tuple
    kd: tuple
    integrator_limit: float
    dt: float
    d_alpha: float           # the derivative's low-pass factor per step
    mass: float
    allocation_inverse: list  # rows of the mixer's inverse allocation
    max_thrust: float


def rate_loop_step(u, plant_state, memory, p: RateLoop) -> list:
    """One step of the PID on the body rates and the mixer: `u` [tau, omega_B] (finite),
    `plant_state` Drake's 13 (q, p, omega_W, v_W), `memory` [integral (3), filtered rate
    derivative (3), previous rate (3), ...]; returns the new memory with the rotor thrusts
    appended (13). torque = J alpha + omega x J omega."""
    qw, qx, qy, qz = plant_state[0:4]
    n = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    R = quat_rotation_rows(qw / n, qx / n, qy / n, qz / n)
    wx, wy, wz = plant_state[7:10]
    omega = [R[0][i] * wx + R[1][i] * wy + R[2][i] * wz for i in range(3)]   # R_WB^T omega_W
    integral, d_filt, alpha = [0.0] * 3, [0.0] * 3, [0.0] * 3
    lim = p.integrator_limit
    for i in range(3):
        error = u[1 + i] - omega[i]
        integral[i] = min(max(memory[i] + error * p.dt, -lim), lim)
        d_raw = -(omega[i] - memory[6 + i]) / p.dt
        d_filt[i] = memory[3 + i] + p.d_alpha * (d_raw - memory[3 + i])
        alpha[i] = p.kp[i] * error + p.ki[i] * integral[i] + p.kd[i] * d_filt[i]
    J = p.J
    Ja = [J[i][0] * alpha[0] + J[i][1] * alpha[1] + J[i][2] * alpha[2] for i in range(3)]
    Jw = [J[i][0] * omega[0] + J[i][1] * omega[1] + J[i][2] * omega[2] for i in range(3)]
    torque = [Ja[0] + omega[1] * Jw[2] - omega[2] * Jw[1],
              Ja[1] + omega[2] * Jw[0] - omega[0] * Jw[2],
              Ja[2] + omega[0] * Jw[1] - omega[1] * Jw[0]]
    thrusts = mix(p.mass * max(u[0], 0.0), torque, p.allocation_inverse, p.max_thrust)
    return integral + d_filt + omega + thrusts.tolist()


class BodyRateController(LeafSystem):
    """Inputs `control` (4), `vehicle_command` (3), `plant_state` (Drake's 13).
    Output `rotor_thrust_command` (4, N), zero while disarmed."""

    def __init__(self, config, inertia, mass: float, rotor_xy, rotor_config):
        super().__init__()
        dt = 1.0 / config.rate_hz
        rc = 2 * np.pi * config.derivative_cutoff_hz * dt
        A = allocation_matrix(rotor_xy, rotor_config.moment_ratio, rotor_config.spin)
        self._loop = RateLoop(
            J=np.asarray(inertia, dtype=float).tolist(), kp=tuple(map(float, config.kp)),
            ki=tuple(map(float, config.ki)), kd=tuple(map(float, config.kd)),
            integrator_limit=float(config.integrator_limit), dt=dt, d_alpha=rc / (1.0 + rc),
            mass=float(mass), allocation_inverse=np.linalg.inv(A).tolist(),
            max_thrust=float(rotor_config.max_thrust))
        self._control = self.DeclareVectorInputPort("control", CONTROL_SIZE)
        self._command = self.DeclareVectorInputPort("vehicle_command", VEHICLE_COMMAND_SIZE)
        self._plant_state = self.DeclareVectorInputPort("plant_state", 13)
        # [integral (3), filtered rate derivative (3), previous rate (3), rotor thrusts (4)]
        self._state = self.DeclareDiscreteState(BasicVector(np.zeros(13)))
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=self._loop.dt, offset_sec=0.0,
                                                update=self._update)
        self.DeclareVectorOutputPort(
            "rotor_thrust_command", 4,
            lambda context, out: out.SetFromVector(
                context.get_discrete_state(self._state).get_value()[9:13]),
            prerequisites_of_calc={self.xd_ticket()})

    def _update(self, context, discrete_state):
        armed = self._command.Eval(context)[0] > 0.5
        if not armed:
            discrete_state.get_mutable_vector(self._state).SetFromVector(np.zeros(13))
            return
        u = self._control.Eval(context).tolist()
        if not all(math.isfinite(v) for v in u):
            u = [9.81, 0.0, 0.0, 0.0]            # never pass a NaN to the motors
        memory = context.get_discrete_state(self._state).get_value().tolist()
        discrete_state.get_mutable_vector(self._state).SetFromVector(rate_loop_step(
            u, self._plant_state.Eval(context).tolist(), memory, self._loop))
