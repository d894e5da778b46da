"""PX4-like body-rate controller and mixer: `control` [tau, omega_B] -> four rotor thrusts.

PID on the body-rate error (derivative on the measurement, low-pass filtered, clamped
integral), torque = J alpha + omega x J omega, then a mixer with PX4's priorities when a
rotor saturates: roll and pitch first, then collective thrust, then yaw.
"""

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from vioquad_drake.core.port_types import CONTROL_SIZE, VEHICLE_COMMAND_SIZE
from vioquad_drake.core.rotations import quat_to_rotation, skew


def allocation_matrix(rotor_xy, moment_ratio: float, spin) -> np.ndarray:
    """Maps rotor thrusts (N) to [total thrust, tau_x, tau_y, tau_z] on the body (FLU)."""
    rotor_xy = np.asarray(rotor_xy, dtype=float)
    return np.vstack([np.ones(len(rotor_xy)), rotor_xy[:, 1], -rotor_xy[:, 0],
                      moment_ratio * np.asarray(spin, dtype=float)])


def mix(total_thrust: float, torque, allocation_inverse: np.ndarray, max_thrust: float):
    """Rotor thrusts in [0, max_thrust] for a wrench, desaturated roll/pitch > thrust > yaw."""
    f_rp = allocation_inverse @ np.array([0.0, torque[0], torque[1], 0.0])
    f_yaw = allocation_inverse @ np.array([0.0, 0.0, 0.0, torque[2]])
    spread = f_rp.max() - f_rp.min()
    if spread > max_thrust:
        f_rp *= max_thrust / spread
    # Collective per rotor, shifted so that roll/pitch fit in [0, max_thrust].
    collective = np.clip(total_thrust / len(f_rp), -f_rp.min(), max_thrust - f_rp.max())
    base = collective + f_rp
    # The largest share k in [0, 1] of the yaw demand that keeps every rotor in range.
    k = 1.0
    for b, y in zip(base, f_yaw):
        if y > 1e-12:
            k = min(k, (max_thrust - b) / y)
        elif y < -1e-12:
            k = min(k, -b / y)
    return np.clip(base + max(k, 0.0) * f_yaw, 0.0, max_thrust)


class BodyRateController(LeafSystem):
    """Inputs `control` (4), `vehicle_command` (3), `plant_state` (Drake's 13).
    Output `rotor_thrust_command` (4, N), zero while disarmed."""

    def __init__(self, config, inertia, mass: float, rotor_xy, rotor_config):
        super().__init__()
        self._J = np.asarray(inertia, dtype=float)
        self._mass = float(mass)
        self._kp = np.asarray(config.kp, dtype=float)
        self._ki = np.asarray(config.ki, dtype=float)
        self._kd = np.asarray(config.kd, dtype=float)
        self._i_limit = float(config.integrator_limit)
        self._dt = 1.0 / config.rate_hz
        rc = 2 * np.pi * config.derivative_cutoff_hz * self._dt
        self._d_alpha = rc / (1.0 + rc)
        self._max_thrust = float(rotor_config.max_thrust)
        A = allocation_matrix(rotor_xy, rotor_config.moment_ratio, rotor_config.spin)
        self._A_inv = np.linalg.inv(A)
        self._control = self.DeclareVectorInputPort("control", CONTROL_SIZE)
        self._command = self.DeclareVectorInputPort("vehicle_command", VEHICLE_COMMAND_SIZE)
        self._plant_state = self.DeclareVectorInputPort("plant_state", 13)
        # [integral (3), filtered rate derivative (3), previous rate (3), rotor thrusts (4)]
        self._state = self.DeclareDiscreteState(BasicVector(np.zeros(13)))
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=self._dt, offset_sec=0.0,
                                                update=self._update)
        self.DeclareVectorOutputPort(
            "rotor_thrust_command", 4,
            lambda context, out: out.SetFromVector(
                context.get_discrete_state(self._state).get_value()[9:13]),
            prerequisites_of_calc={self.xd_ticket()})

    def body_rates(self, plant_state) -> np.ndarray:
        q = plant_state[0:4]
        return quat_to_rotation(q / np.linalg.norm(q)).T @ plant_state[7:10]

    def _update(self, context, discrete_state):
        s = context.get_discrete_state(self._state).get_value()
        armed = self._command.Eval(context)[0] > 0.5
        if not armed:
            discrete_state.get_mutable_vector(self._state).SetFromVector(np.zeros(13))
            return
        u = self._control.Eval(context)
        if not np.all(np.isfinite(u)):
            u = np.array([9.81, 0.0, 0.0, 0.0])  # never pass a NaN to the motors
        omega = self.body_rates(self._plant_state.Eval(context))
        integral, d_filt, omega_prev = s[0:3], s[3:6], s[6:9]
        error = u[1:4] - omega
        integral = np.clip(integral + error * self._dt, -self._i_limit, self._i_limit)
        d_raw = -(omega - omega_prev) / self._dt
        d_filt = d_filt + self._d_alpha * (d_raw - d_filt)
        alpha = self._kp * error + self._ki * integral + self._kd * d_filt
        torque = self._J @ alpha + skew(omega) @ (self._J @ omega)   # at 500 Hz: no np.cross
        thrusts = mix(self._mass * max(u[0], 0.0), torque, self._A_inv, self._max_thrust)
        discrete_state.get_mutable_vector(self._state).SetFromVector(
            np.concatenate([integral, d_filt, omega, thrusts]))
