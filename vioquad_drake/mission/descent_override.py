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

In fallback_descend the attitude and v_z are the FallbackEstimator's where it is connected
(`fallback_attitude`, `fallback_vertical`), whatever the state source: a VIO that reports
healthy again after the mission gave up on it is not flown on.

Sideways. "Level" on a Mahony attitude is not level: on a multirotor the accelerometer sees
thrust plus drag, so a tilt error shows only through the drag it causes (measured: a blind
descent after a VIO failure drifted at 2.1 m/s). On the fallback's own attitude the thrust
therefore leans against the airspeed the rotor drag shows in the accelerometer,
a_xy = -K_VXY v - K_IXY int(v) (rotor drag is
-c omega v in the rotor plane, so f_B,xy = -mu v_air,B with mu = 4 c omega_hover / m,
`drag_per_mass`; low-passed; the integral takes out the tilt error's steady pull). What is
left: an accelerometer bias b_xy reads as airspeed, so the vehicle settles drifting at
|b_xy| / mu (0.15 m/s^2 -> 0.9 m/s at the default vehicle's mu = 0.17 1/s).

Wind. Damping the airspeed alone drifts with the wind, and getting there is a manoeuvre
(measured: in 4.7 m/s of wind it leaned downwind at 2 m/s^2 for 2 s, and in that accelerated
flight the Mahony tilt, pulled toward the thrust axis, fell 14 deg behind the truth; it crashed
at 6 m/s). So while the primary estimate is flown on, the system keeps two low-passed
quantities from it: the *wind* w = v_xy - (drag airspeed), which also takes in a constant
accelerometer bias (it reads as airspeed in both terms, so ground speed = drag airspeed + w is
unbiased until the bias changes), and the *trim*, the horizontal thrust per mass that holds
the current airspeed, -(R f_B)_xy (the accelerometer's in-plane force is all the drag, rotor
and body). At the switch the integral starts at the trim (bumpless: the vehicle keeps the
tilt it needed) and the damping acts on the ground speed. Both low-passes are short (0.5 s):
what they must hold is the offset at the switch, and an accelerometer bias step shows in the
drag reading at once but in the primary's velocity only as it integrates, so a long memory
keeps the old offset (with 2 s, e^(-1.7/2) = 43 % of a 0.125 m/s^2 step was unlearnt when
the divergence alarm rang 1.7 s after it; measured, the descent touched down at 0.85 m/s
sideways). What is left: the wind's and the bias's change since the switch (|db_xy| / mu)
and the primary's velocity error at the switch.
"""

import numpy as np
from pydrake.systems.framework import LeafSystem

from vioquad_drake.core.flatness import attitude_from_thrust
from vioquad_drake.core.port_types import CONTROL_SIZE, GRAVITY, IMU_SIZE, STATE_SIZE, mode_code
from vioquad_drake.core.rotations import quat_to_rotation, quat_to_yaw
from vioquad_drake.estimation.fallback.fallback_estimator import usable_attitude, usable_vertical
from vioquad_drake.mission.supervisor_logic import (SOURCE_INERTIAL, SOURCE_PAD_RELATIVE,
                                                    SOURCE_PRIMARY)
from vioquad_drake.vehicle.wind_force import rotor_speeds

# 1/s, vertical speed loop. On the gear (v_z = 0) the command is g - K_VZ v_d, which must be
# below the touchdown test's 0.95 g (mission/touchdown.py) for the contact to show in the
# command as well as in the landed flag: K_VZ v_d > 0.05 g, i.e. K_VZ > 2.45 at 0.2 m/s.
K_VZ = 3.0
K_ATTITUDE = 6.0  # 1/s, levelling
# The drag airspeed's damping (module docstring).
K_VXY = 1.0       # 1/s
K_IXY = 0.25      # 1/s^2
A_XY_MAX = 3.0    # m/s^2 (17 deg): the trim against 5 m/s of wind (measured ~10 deg) and more
AIRSPEED_TAU_S = 0.5      # low-pass of the drag-measured airspeed (accelerometer noise / mu)
WIND_TAU_S = 0.5          # low-pass of wind and trim while the primary is flown on (docstring)
# [velocity low-passed (2), its integral (2), wind (2), trim (2), in the fallback (1)], in the
# W of the attitude the descent flies on
DAMP_STATE = 9


def drag_per_mass(mass: float, thrust_coefficient: float, rotor_drag_coefficient: float,
                  rotors: int = 4) -> float:
    """mu (1/s): the rotor drag per unit mass and airspeed at hover, rotors c omega_h / m
    (vehicle/wind_force.py's rotor drag at the hover rotor speed)."""
    omega = rotor_speeds(mass * GRAVITY / rotors, thrust_coefficient)
    return float(rotors * rotor_drag_coefficient * omega / mass)


def drag_airspeed_W(specific_force_B, R_WB, mu: float) -> np.ndarray:
    """The horizontal airspeed in W (2) the accelerometer's in-plane specific force shows."""
    v_B = np.array([-specific_force_B[0] / mu, -specific_force_B[1] / mu, 0.0])
    return (R_WB @ v_B)[0:2]


def wind_and_trim_step(damp, v_xy, specific_force_B, R_WB, mu: float, dt: float) -> np.ndarray:
    """The state's wind (v_xy minus the drag airspeed) and trim (the horizontal thrust per
    mass that holds the present airspeed) low-passed one sample, from a velocity v_xy and an
    attitude R_WB in the same W."""
    damp = np.array(damp, dtype=float)
    # the in-plane specific force in W: the drag, whose airspeed (drag_airspeed_W) is -it / mu
    drag_W = R_WB[0:2, 0:2] @ np.asarray(specific_force_B[0:2], float)
    a = dt / (WIND_TAU_S + dt)
    damp[4:6] += a * (np.asarray(v_xy, float) + drag_W / mu - damp[4:6])
    damp[6:8] += a * (-drag_W - damp[6:8])
    return damp


def damp_start(damp, v_ground_xy) -> np.ndarray:
    """Entering the descent: the low-pass at the present ground speed, the integral at the
    trim (the first command keeps the tilt that held the airspeed)."""
    damp = np.array(damp, dtype=float)
    damp[0:2] = v_ground_xy
    damp[2:4] = np.clip(-damp[6:8] / K_IXY, -A_XY_MAX / K_IXY, A_XY_MAX / K_IXY)
    damp[8] = 1.0
    return damp


def damp_step(damp, v_xy, dt: float) -> np.ndarray:
    """The damping state advanced: low-pass of the velocity, then its integral (bounded so
    that it cannot ask more than A_XY_MAX alone)."""
    damp = np.array(damp, dtype=float)
    a = dt / (AIRSPEED_TAU_S + dt)
    damp[0:2] += a * (np.asarray(v_xy, float) - damp[0:2])
    damp[2:4] = np.clip(damp[2:4] + damp[0:2] * dt, -A_XY_MAX / K_IXY, A_XY_MAX / K_IXY)
    return damp


def level_descent_control(state, descent_speed: float, tau_bounds, omega_max,
                          damp=None) -> np.ndarray:
    """[tau, omega_B]: hold level at the current yaw and descend at `descent_speed`. With
    `damp` ([v_xy, int v_xy] of a measured horizontal velocity, `damp_step`) the thrust leans
    against it, a_xy = -K_VXY v - K_IXY int(v) (at most A_XY_MAX), instead of level."""
    q = state[6:10] / np.linalg.norm(state[6:10])
    R = quat_to_rotation(q)
    a_xy = np.zeros(2)
    if damp is not None:
        a_xy = -K_VXY * np.asarray(damp[0:2], float) - K_IXY * np.asarray(damp[2:4], float)
        a_xy *= min(1.0, A_XY_MAX / max(float(np.linalg.norm(a_xy)), 1e-9))
    direction = np.array([[a_xy[0], a_xy[1], GRAVITY]]) / np.linalg.norm([*a_xy, GRAVITY])
    R_level = attitude_from_thrust(direction, np.array([quat_to_yaw(q)]))[0][0]
    E = R_level.T @ R - R.T @ R_level
    e_R = 0.5 * np.array([E[2, 1], E[0, 2], E[1, 0]])
    omega = np.clip(-K_ATTITUDE * e_R, -omega_max, omega_max)
    tilt_cos = max(R[2, 2], 0.5)
    tau = (GRAVITY + K_VZ * (-descent_speed - state[5])) / tilt_cos
    return np.concatenate([[np.clip(tau, *tau_bounds)], omega])


class DescentOverride(LeafSystem):
    """Inputs `control` (4), `mode` (1), `state_estimate` (13), and optionally `source` (1,
    the state-source switch's), `imu` (6: the drag-measured airspeed; needs `mu`,
    `drag_per_mass`), `fallback_attitude` (7) and `fallback_vertical` (3) (the
    FallbackEstimator's: flown on in the descent); output `control` (4).
    The state is updated at `rate_hz`: wind and trim while the primary is flown on, the
    damping while in fallback_descend."""

    def __init__(self, descent_speed: float, tau_bounds, omega_max, mu: float | None = None,
                 rate_hz: float = 200.0):
        super().__init__()
        self._mu = mu
        self._dt = 1.0 / rate_hz
        self._speed = descent_speed
        self._tau_bounds = tuple(tau_bounds)
        self._omega_max = np.asarray(omega_max, dtype=float)
        self._fallback = mode_code("fallback_descend")
        self._control_in = self.DeclareVectorInputPort("control", CONTROL_SIZE)
        self._mode_in = self.DeclareVectorInputPort("mode", 1)
        self._state_in = self.DeclareVectorInputPort("state_estimate", STATE_SIZE)
        self._source_in = self.DeclareVectorInputPort("source", 1)
        self._imu_in = self.DeclareVectorInputPort("imu", IMU_SIZE)
        self._attitude_in = self.DeclareVectorInputPort("fallback_attitude", 7)
        self._vertical_in = self.DeclareVectorInputPort("fallback_vertical", 3)
        self._damp = self.DeclareDiscreteState(DAMP_STATE)
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=self._dt, offset_sec=0.0,
                                                update=self._update)
        self.DeclareVectorOutputPort("control", CONTROL_SIZE, self._calc,
                                     prerequisites_of_calc={self.all_input_ports_ticket(),
                                                            self.xd_ticket()})

    def _own_attitude(self, context):
        return (usable_attitude(self._attitude_in.Eval(context))
                if self._attitude_in.HasValue(context) else None)

    def _descent_state(self, context):
        """The state the descent flies on: the FallbackEstimator's attitude and vertical
        speed where connected (and ready), never a VIO that reports healthy again after the
        mission gave up on it (measured: one came back 1.2 m and a tilt off, and the descent
        levelled on it and flipped); the state estimate's otherwise."""
        state = np.array(self._state_in.Eval(context), dtype=float)
        attitude = self._own_attitude(context)
        if attitude is not None:
            state[6:10], state[10:13] = attitude[0:4], attitude[4:7]
        vertical = (usable_vertical(self._vertical_in.Eval(context))
                    if self._vertical_in.HasValue(context) else None)
        if vertical is not None:
            state[2], state[5] = vertical
        return state

    def _damped(self, context) -> bool:
        """Whether the descent damps the rotor drag's airspeed: on the fallback's own
        attitude, not on the primary's (a VIO that comes back after a fault may still be
        wrong: measured, 1.2 m and a tilted "level"). The pad-relative velocity is not used:
        its alpha-beta filter kicks by metres per second at the first frame after a switch
        (measured, it turned a 2.1 m/s drift into a 5.7 m/s crash)."""
        if self._mu is None or not self._imu_in.HasValue(context):
            return False
        source = (int(self._source_in.Eval(context)[0]) if self._source_in.HasValue(context)
                  else None)
        return (self._own_attitude(context) is not None
                or source in (SOURCE_PAD_RELATIVE, SOURCE_INERTIAL))

    def _measured_velocity(self, context, state, wind):
        """The ground speed to damp, drag airspeed + wind (None: none, or not finite)."""
        f_B = self._imu_in.Eval(context)[0:3]
        if not np.all(np.isfinite(f_B)):
            return None
        R = quat_to_rotation(state[6:10] / np.linalg.norm(state[6:10]))
        return drag_airspeed_W(f_B, R, self._mu) + wind

    def _track(self, context, damp):
        """Outside the fallback: the wind and trim from the primary, while it is flown on."""
        if self._mu is None or not self._imu_in.HasValue(context):
            return damp
        if self._source_in.HasValue(context) and \
                int(self._source_in.Eval(context)[0]) != SOURCE_PRIMARY:
            return damp
        primary = np.asarray(self._state_in.Eval(context), dtype=float)
        f_B = self._imu_in.Eval(context)[0:3]
        if not (np.all(np.isfinite(primary)) and np.all(np.isfinite(f_B))):
            return damp
        # the attitude the descent would fly on (_descent_state's), without building that state
        attitude = self._own_attitude(context)
        q_primary = primary[6:10] / np.linalg.norm(primary[6:10])
        q = q_primary if attitude is None else attitude[0:4] / np.linalg.norm(attitude[0:4])
        # the primary's velocity in the W of the descent's attitude (the fallback's yaw drifts)
        yaw = quat_to_yaw(q) - quat_to_yaw(q_primary)
        c, s = np.cos(yaw), np.sin(yaw)
        v = np.array([[c, -s], [s, c]]) @ primary[3:5]
        return wind_and_trim_step(damp, v, f_B, quat_to_rotation(q), self._mu, self._dt)

    def _update(self, context, discrete_state):
        damp = np.array(context.get_discrete_state(self._damp).get_value())
        if int(self._mode_in.Eval(context)[0]) != self._fallback:
            damp[0:4], damp[8] = 0.0, 0.0            # the damping restarts at each descent
            damp = self._track(context, damp)
        else:
            state = self._descent_state(context)
            v = (self._measured_velocity(context, state, damp[4:6])
                 if self._damped(context) and np.all(np.isfinite(state)) else None)
            if v is not None:
                damp = damp_start(damp, v) if damp[8] < 0.5 else damp_step(damp, v, self._dt)
        discrete_state.get_mutable_vector(self._damp).SetFromVector(damp)

    def _calc(self, context, output):
        if int(self._mode_in.Eval(context)[0]) == self._fallback:
            state = self._descent_state(context)
            if np.all(np.isfinite(state)):
                measured = (self._damped(context)
                            and np.all(np.isfinite(self._imu_in.Eval(context)[0:3])))
                damp = (context.get_discrete_state(self._damp).get_value()[0:4]
                        if measured else None)
                output.SetFromVector(level_descent_control(
                    state, self._speed, self._tau_bounds, self._omega_max, damp=damp))
                return
            output.SetFromVector([0.95 * GRAVITY, 0.0, 0.0, 0.0])  # nothing left: sink gently
            return
        output.SetFromVector(self._control_in.Eval(context))
