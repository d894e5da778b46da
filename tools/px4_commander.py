"""The PX4 semantics of tools/fake_px4.py, without the network: arming and mode rules, the
offboard signal, the offboard-loss failsafe, the land detector, auto-disarm, and what drives the
motors in each mode (offboard rate setpoints through the inverse thrust map; PX4's own hold
and land modes as a position controller). Times are the peer's clock in seconds.

Modelled on PX4 1.14: OFFBOARD is accepted only with > 1 s of >= 2 Hz setpoints; after
COM_OF_LOSS_T without setpoints the failsafe holds for COM_FAIL_ACT_T and then acts
(COM_OBL_RC_ACT: 4 land, 5 hold); an in-air disarm is refused unless forced (param2 21196);
landed for COM_DISARM_LAND disarms; setpoints move the motors only when armed in OFFBOARD.
PRECLAND is the DO_SET_MODE AUTO / PRECLAND flight mode (required, tools/px4_precland.py),
refused without a local position (PX4's mode requirement); a NAV_LAND command is AUTO_LAND
whatever its param2, as PX4's commander has it (PRECISION_LAND_MODE is read from mission items).
"""

import dataclasses
import math

import numpy as np

from vioquad_drake.hardware import frames_ned
from vioquad_drake.control.geometric_controller import GeometricGains, geometric_control
from vioquad_drake.core.port_types import GRAVITY
from vioquad_drake.hardware.mavlink_link import mavlink
from vioquad_drake.hardware.px4_modes import MAIN_AUTO, MAIN_OFFBOARD, SUB_AUTO_LAND, SUB_AUTO_LOITER, \
    SUB_AUTO_PRECLAND, custom_mode_of, encode, mode_name
from vioquad_drake._data.tools.px4_precland import PrecLand, PrecLandParams
from vioquad_drake.core.rotations import quat_to_yaw, yaw_to_quat

R = mavlink
FORCE_DISARM = 21196


@dataclasses.dataclass
class Px4Params:
    COM_OF_LOSS_T: float = 1.0      # s without setpoints before the offboard failsafe
    COM_FAIL_ACT_T: float = 5.0     # s of hold before the failsafe action
    COM_OBL_RC_ACT: int = 4         # failsafe action: 4 land, 5 hold
    COM_DISARM_LAND: float = 2.0    # s landed before auto-disarm
    COM_DISARM_PRFLT: float = 10.0  # s armed without taking off before auto-disarm
    MPC_LAND_SPEED: float = 0.7     # m/s
    LNDMC_TRIG_TIME: float = 1.0    # s of land-detector conditions
    EKF2_EV_QMIN: int = 0           # external vision below this quality is not fused
    precland: PrecLandParams = dataclasses.field(default_factory=PrecLandParams)
    offboard_min_rate_hz: float = 2.0
    offboard_min_time_s: float = 1.0


class Commander:
    """One PX4 vehicle's state. `handle_command` answers COMMAND_LONGs; `step` runs the
    failsafes and the land detector and returns the SimVehicle inputs."""

    def __init__(self, params: Px4Params, thrust_map, gains: GeometricGains, rest_height: float):
        self.p = params
        self.thrust_map = thrust_map
        self.gains = gains
        self.rest_height = rest_height
        self.armed = False
        self.custom_mode = custom_mode_of("hold")
        self.landed = True
        self.ever_airborne = False
        self.arm_time = self.landed_since = 0.0
        self.detector_since = None
        self.stream_start = self.last_setpoint = -math.inf
        self.setpoint = None                 # (t, thrust, rates_FRD)
        self.failsafe_since = None
        self.hold_target = None              # (position W, yaw, t0, descending)
        self.integral = np.zeros(3)
        self.log = []                        # (t, text): mode and arming changes, failsafes
        self.precland = None                 # PrecLand while in AUTO_PRECLAND
        self.landing_target = None           # (t, position W) of the newest LANDING_TARGET
        self.home_z = None                   # z of the vehicle where it armed (PX4's home)
        self._descent = None                 # (z0, t0) of a precland descent
        self.local_position_ok = True        # EKF2's local position (the peer's estimate_healthy)
        self.ground_z = 0.0

    # ---- inputs ----------------------------------------------------------------------------
    @property
    def mode(self) -> str:
        return mode_name(self.custom_mode)

    def offboard_signal_ok(self, t: float) -> bool:
        return (t - self.last_setpoint <= 1.0 / self.p.offboard_min_rate_hz
                and t - self.stream_start > self.p.offboard_min_time_s)

    def on_setpoint(self, t: float, type_mask: int, thrust: float, rates_frd):
        if t - self.last_setpoint > 1.0 / self.p.offboard_min_rate_hz:
            self.stream_start = t
        self.last_setpoint = t
        if type_mask & 128 and np.all(np.isfinite(rates_frd)) and math.isfinite(thrust):
            self.setpoint = (t, float(np.clip(thrust, 0.0, 1.0)), np.asarray(rates_frd, float))

    def _set_mode(self, t: float, custom_mode: int, why: str = ""):
        if custom_mode != self.custom_mode:
            self.custom_mode = custom_mode
            self.hold_target = None
            self.log.append((round(t, 3), f"mode {self.mode}" + (f" ({why})" if why else "")))
            self.precland = None
            if self.mode == "precland":
                self.precland = PrecLand(self.p.precland, self.p.MPC_LAND_SPEED,
                                         self.home_z or 0.0, required=True)
                if self.landing_target is not None:
                    self.precland.on_target(*self.landing_target)

    def on_landing_target(self, t: float, position_W):
        """LANDING_TARGET with position_valid in MAV_FRAME_LOCAL_NED (as PX4 reads it)."""
        self.landing_target = (t, np.asarray(position_W, dtype=float))
        if self.precland is not None:
            self.precland.on_target(t, position_W)

    def _set_armed(self, t: float, armed: bool, why: str = ""):
        if armed != self.armed:
            self.armed = armed
            self.arm_time = t
            self.ever_airborne = False if armed else self.ever_airborne
            self.log.append((round(t, 3), ("armed" if armed else "disarmed")
                             + (f" ({why})" if why else "")))

    def handle_command(self, t: float, msg) -> int:
        """A COMMAND_LONG -> MAV_RESULT."""
        c = msg.command
        if c == R.MAV_CMD_COMPONENT_ARM_DISARM:
            if msg.param1 > 0.5:
                if self.armed:
                    return R.MAV_RESULT_ACCEPTED
                if not self.landed:
                    return R.MAV_RESULT_DENIED
                if self.mode == "offboard" and not self.offboard_signal_ok(t):
                    return R.MAV_RESULT_DENIED
                self._set_armed(t, True)
                return R.MAV_RESULT_ACCEPTED
            if not self.armed:
                return R.MAV_RESULT_ACCEPTED
            if not self.landed and int(round(msg.param2)) != FORCE_DISARM:
                self.log.append((round(t, 3), "disarm refused: in air"))
                return R.MAV_RESULT_DENIED
            self._set_armed(t, False, "commanded")
            return R.MAV_RESULT_ACCEPTED
        if c == R.MAV_CMD_DO_SET_MODE:
            if not int(msg.param1) & R.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return R.MAV_RESULT_UNSUPPORTED
            main, sub = int(msg.param2), int(msg.param3)
            if main == MAIN_OFFBOARD:
                if not self.offboard_signal_ok(t):
                    self.log.append((round(t, 3), "offboard refused: no setpoint stream"))
                    return R.MAV_RESULT_TEMPORARILY_REJECTED
                self.failsafe_since = None
                self._set_mode(t, encode(MAIN_OFFBOARD))
                return R.MAV_RESULT_ACCEPTED
            if main == MAIN_AUTO and sub == SUB_AUTO_PRECLAND and not self.local_position_ok:
                self.log.append((round(t, 3), "precland refused: no local position"))
                return R.MAV_RESULT_TEMPORARILY_REJECTED
            if main == MAIN_AUTO and sub in (SUB_AUTO_LOITER, SUB_AUTO_LAND, SUB_AUTO_PRECLAND):
                self._set_mode(t, encode(main, sub), "commanded")
                return R.MAV_RESULT_ACCEPTED
            return R.MAV_RESULT_DENIED          # manual modes need RC, which the peer has not
        if c == R.MAV_CMD_NAV_LAND:          # "Landing at current position", param2 or not
            self._set_mode(t, encode(MAIN_AUTO, SUB_AUTO_LAND), "commanded")
            return R.MAV_RESULT_ACCEPTED
        return R.MAV_RESULT_UNSUPPORTED

    # ---- the step ----------------------------------------------------------------------------
    def step(self, t: float, state, ground_z: float, dt: float):
        """Failsafes, land detector, auto-disarm; returns (control (4), vehicle_command (3))."""
        p = self.p
        if self.armed and self.mode == "offboard" and t - self.last_setpoint > p.COM_OF_LOSS_T:
            self.failsafe_since = t
            self._set_mode(t, encode(MAIN_AUTO, SUB_AUTO_LOITER), "failsafe: offboard lost")
        if (self.failsafe_since is not None and self.mode == "hold"
                and t - self.failsafe_since >= p.COM_FAIL_ACT_T and p.COM_OBL_RC_ACT == 4):
            self._set_mode(t, encode(MAIN_AUTO, SUB_AUTO_LAND), "failsafe action")
            self.failsafe_since = None
        self.ground_z = ground_z
        if self.armed and self.home_z is None:
            self.home_z = float(state[2])
        if not self.armed:
            self.home_z = None
        control = self._control(t, state, dt)
        self._land_detector(t, state, ground_z, control[0], dt)
        if self.armed and self.landed:
            if self.ever_airborne and t - self.landed_since >= p.COM_DISARM_LAND:
                self._set_armed(t, False, "auto-disarm after landing")
            elif not self.ever_airborne and t - self.arm_time >= p.COM_DISARM_PRFLT:
                self._set_armed(t, False, "auto-disarm: no take-off")
        return control, np.array([1.0 if self.armed else 0.0, 0.0, 0.0])

    def _control(self, t: float, state, dt: float) -> np.ndarray:
        if not self.armed:
            return np.array([0.0, 0.0, 0.0, 0.0])
        if self.mode == "offboard":
            if self.setpoint is None:
                return np.zeros(4)
            _, thrust, rates = self.setpoint
            return np.concatenate([[self.thrust_map.tau(thrust)], frames_ned.frd_to_flu(rates)])
        if self.landed and self.mode in ("hold", "land", "precland"):
            return np.zeros(4)                   # PX4 idles on the ground in auto modes
        if self.mode == "precland":
            return self._precland_control(t, state, dt)
        return self._position_control(t, state, dt)

    def _precland_control(self, t, state, dt):
        p_set, speed = self.precland.step(t, state[0:3], self.landed)
        self.log.extend(self.precland.log)
        self.precland.log.clear()
        if speed > 0:
            if self._descent is None:
                self._descent = (float(state[2]), t)
            z0, t0 = self._descent
            p_set = np.array([p_set[0], p_set[1], z0 - speed * (t - t0)])
        else:
            self._descent = None
        if self.hold_target is None:
            self.hold_target = (None, quat_to_yaw(state[6:10]), t, False)
            self.integral = np.zeros(3)
        x_d = np.zeros(10)
        x_d[0:3] = p_set
        x_d[5] = -speed
        x_d[6:10] = yaw_to_quat(self.hold_target[1])
        u, self.integral = geometric_control(state, x_d, np.array([GRAVITY, 0.0, 0.0, 0.0]),
                                             np.zeros(3), self.integral, self.gains, dt)
        return u

    def _position_control(self, t, state, dt):
        """PX4's hold (position) and land (descend at MPC_LAND_SPEED) with the project's
        geometric controller in place of PX4's multicopter position controller."""
        descending = self.mode == "land"
        if self.hold_target is None or self.hold_target[3] != descending:
            self.hold_target = (np.array(state[0:3]), quat_to_yaw(state[6:10]), t, descending)
            self.integral = np.zeros(3)
        p0, yaw, t0, _ = self.hold_target
        x_d = np.zeros(10)
        x_d[0:3] = p0
        if descending:
            x_d[2] = p0[2] - self.p.MPC_LAND_SPEED * (t - t0)
            x_d[5] = -self.p.MPC_LAND_SPEED
        x_d[6:10] = yaw_to_quat(yaw)
        u_d = np.array([GRAVITY, 0.0, 0.0, 0.0])
        a_d = np.zeros(3)                         # hold and land: no feedforward
        u, self.integral = geometric_control(state, x_d, u_d, a_d, self.integral, self.gains, dt)
        return u

    def _land_detector(self, t, state, ground_z, tau, dt):
        height = state[2] - ground_z - self.rest_height
        if self.landed:
            if self.armed and (height > 0.05 or state[5] > 0.3):
                self.landed, self.detector_since = False, None
                self.ever_airborne = True
                self.log.append((round(t, 3), "takeoff detected"))
            return
        # PX4's conditions: low thrust, no vertical or horizontal motion, no rotation.
        calm = (tau < 0.3 * GRAVITY and abs(state[5]) < 0.25
                and np.linalg.norm(state[3:5]) < 1.5 and np.linalg.norm(state[10:13]) < 0.35)
        if not self.armed:
            calm = height < 0.05 and np.linalg.norm(state[3:6]) < 0.3
        if not calm:
            self.detector_since = None
            return
        if self.detector_since is None:
            self.detector_since = t
        if t - self.detector_since >= self.p.LNDMC_TRIG_TIME or not self.armed:
            self.landed, self.landed_since = True, t
            self.log.append((round(t, 3), "landed"))

    def landed_state(self) -> int:
        if self.landed:
            return R.MAV_LANDED_STATE_ON_GROUND
        return (R.MAV_LANDED_STATE_LANDING if self.mode in ("land", "precland")
                else R.MAV_LANDED_STATE_IN_AIR)
