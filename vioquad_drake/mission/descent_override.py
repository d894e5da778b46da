"""`DescentOverride`: between the controller and the vehicle, the blind descent of the
fallback: when the mission is in `fallback_descend` (no trustworthy position), the command is
level attitude at the current yaw and a slow descent on the state estimate's vertical speed,
whatever the position controller would do. Otherwise the controller's command passes through.

The state it gets in the fallback is the state-source switch's: attitude from the
FallbackEstimator's Mahony filter and v_z from its baro/rangefinder Kalman filter (IMU dead
reckoning only without them), never the failed VIO's. The law,
    tau = (g + K_VZ (-v_d - v_z)) / cos(tilt),   omega = -K_ATTITUDE e_R (level, same yaw),
sinks at v_d (0.2 m/s by default) whatever the height: it does not need z, so a drifting height
cannot make it land hard; the touchdown speed is v_d plus the v_z estimate's error.
"""

import numpy as np
from pydrake.systems.framework import LeafSystem

from vioquad_drake.core.flatness import attitude_from_thrust
from vioquad_drake.core.port_types import CONTROL_SIZE, GRAVITY, STATE_SIZE, mode_code
from vioquad_drake.core.rotations import quat_to_rotation, quat_to_yaw

# 1/s, vertical speed loop. On the gear (v_z = 0) the command is g - K_VZ v_d, which must be
# below the touchdown test's 0.95 g (mission/touchdown.py) for the contact to show in the
# command as well as in the landed flag: K_VZ v_d > 0.05 g, i.e. K_VZ > 2.45 at 0.2 m/s.
K_VZ = 3.0
K_ATTITUDE = 6.0  # 1/s, levelling


def level_descent_control(state, descent_speed: float, tau_bounds, omega_max) -> np.ndarray:
    """[tau, omega_B]: hold level at the current yaw and descend at `descent_speed`."""
    q = state[6:10] / np.linalg.norm(state[6:10])
    R = quat_to_rotation(q)
    R_level = attitude_from_thrust(np.array([[0.0, 0.0, 1.0]]), np.array([quat_to_yaw(q)]))[0][0]
    E = R_level.T @ R - R.T @ R_level
    e_R = 0.5 * np.array([E[2, 1], E[0, 2], E[1, 0]])
    omega = np.clip(-K_ATTITUDE * e_R, -omega_max, omega_max)
    tilt_cos = max(R[2, 2], 0.5)
    tau = (GRAVITY + K_VZ * (-descent_speed - state[5])) / tilt_cos
    return np.concatenate([[np.clip(tau, *tau_bounds)], omega])


class DescentOverride(LeafSystem):
    """Inputs `control` (4), `mode` (1), `state_estimate` (13); output `control` (4)."""

    def __init__(self, descent_speed: float, tau_bounds, omega_max):
        super().__init__()
        self._speed = descent_speed
        self._tau_bounds = tuple(tau_bounds)
        self._omega_max = np.asarray(omega_max, dtype=float)
        self._fallback = mode_code("fallback_descend")
        self._control_in = self.DeclareVectorInputPort("control", CONTROL_SIZE)
        self._mode_in = self.DeclareVectorInputPort("mode", 1)
        self._state_in = self.DeclareVectorInputPort("state_estimate", STATE_SIZE)
        self.DeclareVectorOutputPort("control", CONTROL_SIZE, self._calc)

    def _calc(self, context, output):
        if int(self._mode_in.Eval(context)[0]) == self._fallback:
            state = self._state_in.Eval(context)
            if np.all(np.isfinite(state)):
                output.SetFromVector(level_descent_control(
                    state, self._speed, self._tau_bounds, self._omega_max))
                return
            output.SetFromVector([0.95 * GRAVITY, 0.0, 0.0, 0.0])  # nothing left: sink gently
            return
        output.SetFromVector(self._control_in.Eval(context))
