"""`MavlinkVehicle`: PX4 over MAVLink as a LeafSystem, the drop-in for SimVehicle's ports.

In: `control` [tau, omega_B FLU], `vehicle_command` [arm, offboard, land (port_types.LAND_*)],
`state_estimate` (13, optional: when connected it goes to PX4 as external-vision ODOMETRY at
`odometry_rate_hz`),
`vio_status` (optional: the VIO's resets and marginals for ODOMETRY's reset_counter,
covariances and quality).
Out: `imu` (HIGHRES_IMU, FLU), `fcu_state` (PX4's own estimate: ATTITUDE_QUATERNION +
LOCAL_POSITION_NED or ODOMETRY, in W), `vehicle_status` (HEARTBEAT, EXTENDED_SYS_STATE,
SYS_STATUS; estimate_ok from a fresh ESTIMATOR_STATUS), `barometer` (2: [altitude m in W,
valid] from ALTITUDE's altitude_local, PX4's baro-referenced height, plus the local origin's
z) and `rangefinder` (2: [range m, valid] from
a downward DISTANCE_SENSOR), each valid while its newest message is in range and at most
ALTITUDE_SENSOR_MAX_AGE_S old (never received: valid 0, value 0), and for logs and metrics
`true_state` (SITL: HIL_STATE_QUATERNION ground truth; hardware: the same as `fcu_state`, there
being no truth), `gear_contact`, `rotor_thrusts`.

Nothing here blocks: `MavlinkLink`'s receive thread fills the telemetry; a periodic update at
the IMU rate latches it into the state (so outputs are functions of the context), a periodic
update at `setpoint_rate_hz` runs `offboard_policy.policy_step` and sends COMMAND_LONGs and the
SET_ATTITUDE_TARGET (type_mask 128, thrust through the thrust map): in lockstep itself, in real
time by offering it to the link's `SetpointSender`, whose thread streams the newest offer at a
fixed rate whatever the diagram is doing. Diagram time t is the flight
clock minus `epoch` (set by `vioquad fly` when the run starts).

The run's report (the policy's events, the setpoints sent) goes to the `diagnostics` logger
(core.diagnostics): it decides nothing, and a run on a live link cannot be re-run from a copy
of its Context anyway.
"""

import dataclasses

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

from vioquad_drake.core.diagnostics import RunDiagnostics
from vioquad_drake.core.port_types import (CONTROL_SIZE, STATE_SIZE, VEHICLE_COMMAND_SIZE,
                                           PadEstimate, VehicleStatus, VioStatus)
from vioquad_drake.hardware import frames_ned
from vioquad_drake.hardware.mavlink_link import mavlink
from vioquad_drake.hardware.offboard_policy import AutopilotView, PolicyState, policy_step
from vioquad_drake.hardware.px4_modes import MAIN_AUTO, MAIN_OFFBOARD, SUB_AUTO_PRECLAND
from vioquad_drake.hardware.thrust_map import ThrustMap

# Latched vector state: [imu (6), fcu_state (13), true_state (13), gear (1), rotors (4),
# imu_time (1, flight clock)].
_IMU, _FCU, _TRUTH, _GEAR, _ROTORS, _IMU_TIME = (slice(0, 6), slice(6, 19), slice(19, 32),
                                                 slice(32, 33), slice(33, 37), slice(37, 38))
_LATCH_SIZE = 38
ALTITUDE_SENSOR_MAX_AGE_S = 0.5           # older ALTITUDE / DISTANCE_SENSOR: not valid
# PX4's onboard profile streams ESTIMATOR_STATUS at 1 Hz: one missed message (plus latency) is
# stale, one period late is not.
ESTIMATOR_STATUS_MAX_AGE_S = 1.5
LANDED_ON_GROUND = 1                      # MAV_LANDED_STATE_ON_GROUND

COMMANDS = {   # policy request -> (MAV_CMD, params)
    "arm": (mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1.0,)),
    "disarm": (mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (0.0,)),
    "offboard": (mavlink.MAV_CMD_DO_SET_MODE,
                 (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MAIN_OFFBOARD, 0.0)),
    "land": (mavlink.MAV_CMD_NAV_LAND, (0.0, 0.0, 0.0, float("nan"), float("nan"),
                                        float("nan"), float("nan"))),
    # The PRECLAND flight mode (PX4 runs it in the required mode: it searches when it sees no
    # target). Not NAV_LAND's PRECISION_LAND_MODE: PX4's commander lands a NAV_LAND command
    # normally, the mode is read from mission items only (docs/HARDWARE.md).
    "precland": (mavlink.MAV_CMD_DO_SET_MODE,
                 (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MAIN_AUTO, SUB_AUTO_PRECLAND)),
}


@dataclasses.dataclass
class LatchConfig:
    """How telemetry becomes `fcu_state` and friends."""
    fcu_origin_W: np.ndarray            # PX4's local origin in W
    max_rotor_thrust: float             # N at actuator output 1 (log only)
    rest_height: float                  # h_r, for SITL's gear contact from the truth
    ground_height: object               # callable (x, y) -> ground z in W
    highest_surface: float = 0.0        # z of the highest place to land (the motors-off guard)


def _newest(samples, t_flight: float, lockstep: bool):
    """The newest (t, ...) sample; in lockstep the newest not after the diagram's time."""
    for sample in reversed(samples):
        if not lockstep or sample[0] <= t_flight + 1e-6:
            return sample
    return None


def latch_telemetry(tel, t_flight: float, lockstep: bool, cfg: LatchConfig, previous) -> np.ndarray:
    """The latched vector from a telemetry snapshot (pure; `previous` where nothing is new)."""
    out = np.array(previous, dtype=float)
    imu = _newest(tel.imu, t_flight, lockstep)
    if imu is not None:
        t_imu, accel, gyro = imu
        out[_IMU] = np.concatenate([frames_ned.frd_to_flu(accel), frames_ned.frd_to_flu(gyro)])
        out[_IMU_TIME] = t_imu
    attitude = _newest(tel.attitude, t_flight, lockstep)
    position = _newest(tel.local_position, t_flight, lockstep)
    odometry = _newest(tel.odometry, t_flight, lockstep)
    sources = [m for m in (position, odometry) if m is not None]
    if attitude is not None and sources:
        newest = max(sources, key=lambda m: m[0])
        q, rates = attitude[1], attitude[2]
        if newest is odometry and odometry[0] >= attitude[0]:
            q, rates = odometry[3], odometry[4]
        state = frames_ned.ned_to_state(newest[1], newest[2], q, rates)
        state[0:3] += cfg.fcu_origin_W
        out[_FCU] = state
    truth = _newest(tel.truth, t_flight, lockstep)
    if truth is not None:
        out[_TRUTH] = truth[1]
        x, y, z = out[_TRUTH][0:3]
        out[_GEAR] = float(z - cfg.ground_height(x, y) <= cfg.rest_height + 0.003)
    else:
        out[_TRUTH] = out[_FCU]
        out[_GEAR] = float(tel.landed_state == LANDED_ON_GROUND)
    if tel.actuators is not None:
        out[_ROTORS] = np.clip(tel.actuators[1][:4], 0.0, 1.0) * cfg.max_rotor_thrust
    return out


def _fresh_value(samples, t_flight: float, lockstep: bool,
                 max_age: float = ALTITUDE_SENSOR_MAX_AGE_S):
    """The newest sample's value if valid and fresh, else None. Fresh: at most `max_age` since
    it was stamped or, later, arrived (a peer behind real time stamps its data late, but while
    its messages come they are PX4's newest)."""
    sample = _newest(samples, t_flight, lockstep)
    if sample is None or not sample[2]:
        return None
    return sample[1] if t_flight - max(sample[0], sample[3]) <= max_age else None


def latch_estimate_ok(tel, t_flight: float, lockstep: bool) -> bool:
    """PX4's estimate is healthy for a LAND: the newest ESTIMATOR_STATUS says so and is fresh
    (`tel`: LinkTelemetry; pure)."""
    return _fresh_value(tel.estimator, t_flight, lockstep, ESTIMATOR_STATUS_MAX_AGE_S) is not None


def latch_altitude_sensors(tel, t_flight: float, lockstep: bool, origin_z: float) -> np.ndarray:
    """[baro altitude in W, valid, range, valid] from the newest ALTITUDE and DISTANCE_SENSOR
    (`tel`: LinkTelemetry), each invalid (and 0) when stale, absent or invalid (pure)."""
    out = np.zeros(4)
    altitude = _fresh_value(tel.altitude, t_flight, lockstep)
    if altitude is not None:
        out[0:2] = altitude + origin_z, 1.0
    distance = _fresh_value(tel.distance, t_flight, lockstep)
    if distance is not None:
        out[2:4] = distance, 1.0
    return out


QUALITY_BEST_STD_M, QUALITY_WORST_STD_M = 0.01, 1.0


def odometry_extras(state_enu, status) -> dict:
    """What ODOMETRY says beside the state, from the VIO's `vio_status` (None: no VIO):
    covariances in PX4's frames, reset_counter (the VIO's resets; PX4 re-anchors its fusion
    when it changes) and quality (-1 failed: not initialised or unhealthy; 0 unknown; else
    100 at a position std <= 1 cm falling log-linearly to 1 at >= 1 m)."""
    if status is None:
        return {}
    out = {"reset_counter": int(status.resets)}
    if not (status.initialised and status.healthy):
        return {**out, "quality": -1}
    if status.pose_covariance is None or status.velocity_covariance is None:
        return {**out, "quality": 0}
    pose, velocity = frames_ned.odometry_covariances(state_enu, status.pose_covariance,
                                                     status.velocity_covariance)
    std = float(np.sqrt(max(np.max(np.diag(status.pose_covariance)[3:6]), 0.0)))
    span = np.log(QUALITY_WORST_STD_M / QUALITY_BEST_STD_M)
    frac = np.clip(np.log(QUALITY_WORST_STD_M / max(std, 1e-9)) / span, 0.0, 1.0)
    return {**out, "pose_covariance": pose, "velocity_covariance": velocity,
            "quality": int(round(1 + 99 * frac))}


def landing_target_ned(p_WA, fcu_origin_W) -> np.ndarray:
    """The pad centre in PX4's local NED frame (LANDING_TARGET, MAV_FRAME_LOCAL_NED)."""
    return frames_ned.enu_to_ned(np.asarray(p_WA, dtype=float) - np.asarray(fcu_origin_W))


def status_from(tel, link_ok: bool, estimate_ok: bool = False) -> VehicleStatus:
    return VehicleStatus(armed=tel.armed, mode=tel.mode,
                         landed=tel.landed_state == LANDED_ON_GROUND, link_ok=link_ok,
                         battery_v=tel.battery_v, estimate_ok=estimate_ok)


class MavlinkVehicle(LeafSystem):
    """See the module docstring. `link` is a started `MavlinkLink`."""

    def __init__(self, config, link, latch: LatchConfig, imu_rate_hz: float = 200.0,
                 diagnostics: RunDiagnostics | None = None):
        super().__init__()
        self.diagnostics = diagnostics if diagnostics is not None else RunDiagnostics()
        self._config = config
        self.link = link
        self._latch = latch
        self._thrust_map = ThrustMap(config.thrust_map)
        self.epoch = 0.0                         # flight clock at diagram time 0
        self._control = self.DeclareVectorInputPort("control", CONTROL_SIZE)
        self._command = self.DeclareVectorInputPort("vehicle_command", VEHICLE_COMMAND_SIZE)
        self._estimate = self.DeclareVectorInputPort("state_estimate", STATE_SIZE)
        self._vio_status = self.DeclareAbstractInputPort("vio_status",
                                                         AbstractValue.Make(VioStatus()))
        self._pad = self.DeclareAbstractInputPort("pad_estimate", AbstractValue.Make(PadEstimate()))
        self.landing_targets_sent = 0
        initial = np.full(_LATCH_SIZE, np.nan)
        initial[_GEAR], initial[_ROTORS], initial[_IMU_TIME] = 1.0, 0.0, -np.inf
        self._latched = self.DeclareDiscreteState(BasicVector(initial))
        self._altitude_sensors = self.DeclareDiscreteState(BasicVector(np.zeros(4)))
        self._status = self.DeclareAbstractState(AbstractValue.Make(VehicleStatus(link_ok=False)))
        self._policy = self.DeclareAbstractState(AbstractValue.Make(PolicyState()))
        self.DeclareInitializationUnrestrictedUpdateEvent(self._update_latch)
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_sec=1.0 / imu_rate_hz, offset_sec=0.0,
                                                    update=self._update_latch)
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_sec=1.0 / config.setpoint_rate_hz,
                                                    offset_sec=0.0, update=self._update_policy)
        self.DeclarePeriodicPublishEvent(period_sec=1.0 / config.odometry_rate_hz, offset_sec=0.0,
                                         publish=self._publish_odometry)
        for name, part in (("imu", _IMU), ("fcu_state", _FCU), ("true_state", _TRUTH),
                           ("gear_contact", _GEAR), ("rotor_thrusts", _ROTORS)):
            self.DeclareVectorOutputPort(
                name, part.stop - part.start,
                lambda c, out, part=part: out.SetFromVector(
                    c.get_discrete_state(self._latched).get_value()[part]),
                prerequisites_of_calc={self.xd_ticket()})
        for name, part in (("barometer", slice(0, 2)), ("rangefinder", slice(2, 4))):
            self.DeclareVectorOutputPort(
                name, 2, lambda c, out, part=part: out.SetFromVector(
                    c.get_discrete_state(self._altitude_sensors).get_value()[part]),
                prerequisites_of_calc={self.xd_ticket()})
        # The sample time of `imu` on the diagram's clock (-1 before the first), as SimVehicle's.
        self.DeclareVectorOutputPort(
            "imu_time", 1, lambda c, out: out.SetFromVector([max(
                c.get_discrete_state(self._latched).get_value()[_IMU_TIME][0] - self.epoch, -1.0)]),
            prerequisites_of_calc={self.xd_ticket()})
        self.DeclareAbstractOutputPort(
            "vehicle_status", lambda: AbstractValue.Make(VehicleStatus()),
            lambda c, out: out.set_value(c.get_abstract_state(self._status).get_value()),
            prerequisites_of_calc={self.abstract_state_ticket(self._status)})

    @property
    def events(self) -> list:
        """(diagram time, text) of the policy's events in this run (from `diagnostics`)."""
        return self.diagnostics.values(self, "policy_events")

    @property
    def setpoints_sent(self) -> int:
        return len(self.diagnostics.values(self, "setpoint_t"))

    def flight_time(self, context) -> float:
        return context.get_time() + self.epoch

    def _update_latch(self, context, state):
        link = self.link
        with link.lock:
            tel = link.telemetry
            previous = context.get_discrete_state(self._latched).get_value()
            latched = latch_telemetry(tel, self.flight_time(context), link.lockstep, self._latch,
                                      previous)
            altitude_sensors = latch_altitude_sensors(tel, self.flight_time(context),
                                                      link.lockstep, self._latch.fcu_origin_W[2])
            status = status_from(tel, link.link_ok, link.link_ok and latch_estimate_ok(
                tel, self.flight_time(context), link.lockstep))
        state.get_mutable_discrete_state(self._latched).set_value(latched)
        state.get_mutable_discrete_state(self._altitude_sensors).set_value(altitude_sensors)
        state.get_mutable_abstract_state(self._status).set_value(status)

    def _update_policy(self, context, state):
        link = self.link
        t_flight = self.flight_time(context)
        pending = link.pending_commands()
        with link.lock:
            tel = link.telemetry
            view = AutopilotView(now=link.now(), link_ok=link.link_ok, armed=tel.armed,
                                 mode=tel.mode, landed=tel.landed_state == LANDED_ON_GROUND,
                                 battery_v=tel.battery_v, streaming_for=link.streaming_for(),
                                 pending=pending)
        fcu = context.get_discrete_state(self._latched).get_value()[_FCU]
        if np.isfinite(fcu[2]):
            view.height = float(fcu[2] - self._latch.rest_height - self._latch.highest_surface)
        policy = context.get_abstract_state(self._policy).get_value()
        new_policy, out = policy_step(policy, view, self._command.Eval(context),
                                      self._control.Eval(context), t_flight, self._config)
        state.get_mutable_abstract_state(self._policy).set_value(new_policy)
        setpoint = None
        if out.setpoint is not None:
            rates_frd = frames_ned.flu_to_frd(out.setpoint[1:4])
            thrust = 0.0 if not out.setpoint[0] > 0 else self._thrust_map.thrust(out.setpoint[0])
            setpoint = (thrust, rates_frd)
            self.diagnostics.record(self, "setpoint_t", context.get_time())
        if link.sender is not None:          # real time: the sender thread streams it
            link.sender.offer(t_flight, setpoint)
        elif setpoint is not None:
            link.send_setpoint(t_flight, *setpoint, max_age=self._config.setpoint_timeout_s)
        for name in out.requests:
            command, params = COMMANDS["precland" if name == "land" and
                                       self._config.land_mode == "precland" else name]
            link.command(command, params, name=name)
        for text in out.events:
            self.diagnostics.record(self, "policy_events", (round(context.get_time(), 3), text))
            link.event(text)

    def _publish_odometry(self, context):
        self._publish_landing_target(context)
        if not self._estimate.HasValue(context) or not self.link.link_ok:
            return
        x = self._estimate.Eval(context)
        if np.all(np.isfinite(x)) and np.linalg.norm(x[6:10]) > 0.5:
            status = (self._vio_status.Eval(context) if self._vio_status.HasValue(context)
                      else None)
            self.link.send_odometry(self.flight_time(context), x, **odometry_extras(x, status))

    def _publish_landing_target(self, context):
        """The pad estimate as LANDING_TARGET, while a detection is fresh (PX4 takes a
        target as visible while the messages come; PLD_BTOUT after the last it is lost)."""
        if not self._pad.HasValue(context) or not self.link.link_ok:
            return
        pad = self._pad.Eval(context)
        if not (pad.valid and pad.visible):
            return
        p_N = landing_target_ned(pad.X_WA.translation(), self._latch.fcu_origin_W)
        if np.all(np.isfinite(p_N)):
            self.link.send_landing_target(pad.t_last + self.epoch, p_N,
                                          frames_ned.quat_enu_flu_to_ned_frd(
                                              pad.X_WA.rotation().ToQuaternion().wxyz()))
            self.landing_targets_sent += 1

    def summary_fields(self, root_context) -> dict:
        """For summary.json (run_outputs): the link's counters and this run's report."""
        latency = self.link.latency_s()
        return {"mavlink_setpoints_sent": self.setpoints_sent,
                "mavlink_odometry_sent": self.link.odometry_sent,
                "mavlink_latency_ms": None if latency is None else latency * 1e3,
                "mavlink_events": list(self.link.events)}
