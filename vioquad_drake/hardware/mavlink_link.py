"""The MAVLink side of `MavlinkVehicle`: one connection, a receive thread, no blocking calls
on the simulator's thread.

The receive thread owns the socket's reads: it parses every message into `Telemetry` (under a
lock), answers and sends TIMESYNC, sends the 1 Hz HEARTBEAT of an onboard controller, retries
COMMAND_LONGs that got no COMMAND_ACK and watches the autopilot's heartbeat (link lost after
`link_timeout_s`). The simulator's thread only copies snapshots and sends (UDP sends do not
block), under a send lock because pymavlink's encoder is not thread-safe.

Clocks. `now()` is the flight clock in seconds. In real time it is our monotonic clock since the
link was created, and TIMESYNC estimates the autopilot's clock offset and the latency. In
lockstep (SITL) the autopilot's clock is the only clock: `now()` is the peer's time as its
SYSTEM_TIME messages report it, and we answer with our own SYSTEM_TIME once the diagram has
caught up (see tools/fake_px4.py). That protocol is the project peer's own, announced by a
NAMED_VALUE_INT "VQLOCKSTEP": `vioquad fly` refuses lockstep with anything that does not
announce it (PX4 SITL never offers lockstep to an offboard client: it is flown in real time,
its clock followed through TIMESYNC).

PX4's altitude sensors and estimator flags are parsed into `LinkTelemetry`
(hardware/px4_telemetry.py).
"""

import collections
import select
import threading
import time

import numpy as np

from vioquad_drake.hardware import frames_ned, px4_modes
from vioquad_drake.hardware.mavlink_common import (  # noqa: F401  (re-exported)
    LOCKSTEP_ANNOUNCE, MAV_RESULT_NAMES, STREAM_GAP_S, TYPE_MASK_BODY_RATES, CommandHandle,
    Telemetry, local_port, mavlink, mavutil, open_connection, receive_wait)
from vioquad_drake.hardware.px4_telemetry import LinkTelemetry, distance_reading, estimate_healthy


class MavlinkLink:
    """A MAVLink connection to one autopilot. See the module docstring."""

    def __init__(self, config, lockstep: bool = False, url: str | None = None,
                 home: frames_ned.GeoHome = frames_ned.GeoHome()):
        self.config = config
        self.lockstep = lockstep
        self.url = url or config.url
        self.home = home
        self._boot = time.monotonic()
        self.conn = open_connection(self.url, config.source_system, config.source_component)
        self.target_system = config.target_system
        self.target_component = 1                     # MAV_COMP_ID_AUTOPILOT1
        self.telemetry = LinkTelemetry()
        self.lock = threading.Lock()
        self._send_lock = threading.Lock()
        self._clock_changed = threading.Condition(self.lock)
        self.peer_time = 0.0                         # lockstep: the autopilot's clock
        self.peer_time_seen = False
        self.last_rx_wall = -np.inf                  # monotonic time of the last message
        self.link_ok = False
        self.link_up_time = None
        self.link_lost_time = None
        self.events = []                             # (flight clock, text)
        self.timesync = []                           # (rtt s, offset s = autopilot - ours)
        self.clock_offset = None                     # autopilot - ours, s (real time)
        self.setpoint_times = collections.deque(maxlen=4096)    # PX4's clock at each send
        self.setpoint_ages = collections.deque(maxlen=4096)     # now - the setpoint's stamp
        self.stream_start = self.last_setpoint = -np.inf   # flight clock, what went out
        self.odometry_sent = 0
        self.sender = None                           # real time: a started SetpointSender
        self.lockstep_announced = False              # the peer speaks the lockstep protocol
        self.params = {}                             # PX4 parameters read (PARAM_VALUE)
        self._commands = {}                          # command id -> CommandHandle in flight
        self._queued = collections.defaultdict(collections.deque)
        self._running = False
        self._thread = None

    # ---- clocks -------------------------------------------------------------------------
    def wall(self) -> float:
        return time.monotonic() - self._boot

    def now(self) -> float:
        return self.peer_time if self.lockstep else self.wall()

    def to_ours(self, t_autopilot: float, arrival: float) -> float:
        """An autopilot timestamp (s) on our flight clock."""
        if self.lockstep:
            return t_autopilot
        return arrival if self.clock_offset is None else t_autopilot - self.clock_offset

    def latency_s(self) -> float | None:
        """Half the median TIMESYNC round trip."""
        if not self.timesync:
            return None
        return float(np.median([rtt for rtt, _ in self.timesync])) / 2

    # ---- lifecycle ------------------------------------------------------------------------
    def start(self):
        if self._running:
            return self
        self._running = True
        self._thread = threading.Thread(target=self._run, name="mavlink-rx", daemon=True)
        self._thread.start()
        return self

    def close(self):
        self._running = False
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        try:
            self.conn.close()
        except OSError:
            pass

    def event(self, text: str):
        with self.lock:
            self.events.append((round(self.now(), 3), text))

    def wait_link(self, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.link_ok:
                return True
            time.sleep(0.01)
        return self.link_ok

    def wait_peer_time(self, after: float, timeout: float) -> float | None:
        """Lockstep: block (outside any system's step) until the peer's clock passes `after`."""
        with self._clock_changed:
            ok = self._clock_changed.wait_for(
                lambda: ((self.peer_time_seen and self.peer_time > after + 1e-9)
                         or not self._running),
                timeout=timeout)
            return self.peer_time if ok and self._running else None

    def wait_lockstep(self, after: float, timeout: float) -> float | None:
        """Lockstep: the peer's next time after `after`; a slow peer is waited for while its
        messages keep coming, None once nothing has come for `timeout` s."""
        while self._running:
            t = self.wait_peer_time(after, 0.25)
            if t is not None:
                return t
            if time.monotonic() - self.last_rx_wall > timeout:
                return None
        return None

    def mark_lost(self, reason: str):
        if self.link_ok:
            self.link_ok = False
            self.link_lost_time = self.now()
            self.event(f"link lost: {reason}")

    # ---- sending (any thread) -----------------------------------------------------------------
    def _send(self, fn, *args):
        with self._send_lock:
            try:
                fn(*args)
            except OSError:
                pass          # a full or vanished link must not take the simulator down

    def send_setpoint(self, t: float, thrust: float, rates_frd, max_age: float | None = None):
        """SET_ATTITUDE_TARGET, type_mask 128: body rates (FRD), thrust in [0, 1]; dropped if
        older than `max_age` when it would go out (load can delay it). Returns whether sent."""
        thrust = float(np.clip(thrust, 0.0, 1.0))
        rates = [float(r) for r in rates_frd]
        if not (np.isfinite(thrust) and np.all(np.isfinite(rates))):
            return False
        now = self.now()
        if max_age is not None and now - t > max_age:
            return False
        self._send(self.conn.mav.set_attitude_target_send, int(t * 1e3) & 0xFFFFFFFF,
                   self.target_system, self.target_component, TYPE_MASK_BODY_RATES,
                   [1.0, 0.0, 0.0, 0.0], rates[0], rates[1], rates[2], thrust)
        self.setpoint_times.append(now)
        self.setpoint_ages.append(now - t)
        if now - self.last_setpoint > STREAM_GAP_S:
            self.stream_start = now
        self.last_setpoint = now
        return True

    def streaming_for(self) -> float:
        """How long setpoints have gone out without a gap PX4 would notice (> 0.5 s)."""
        now = self.now()
        return 0.0 if now - self.last_setpoint > STREAM_GAP_S else now - self.stream_start

    def send_odometry(self, t: float, state_enu, pose_covariance=None, velocity_covariance=None,
                      reset_counter: int = 0, quality: int = 0):
        """`state_estimate` as external-vision ODOMETRY (LOCAL_FRD pose, BODY_FRD velocity);
        covariances as MAVLink's 21-element upper triangles (None: unknown, first entry NaN)."""
        s = frames_ned.state_to_ned(state_enu)
        nan_cov = [float("nan")] + [0.0] * 20
        self._send(self.conn.mav.odometry_send, int(max(t, 0.0) * 1e6),
                   mavlink.MAV_FRAME_LOCAL_FRD, mavlink.MAV_FRAME_BODY_FRD,
                   *[float(v) for v in s.position], [float(v) for v in s.quaternion],
                   *[float(v) for v in s.velocity_body()], *[float(v) for v in s.rates],
                   list(pose_covariance) if pose_covariance is not None else nan_cov,
                   list(velocity_covariance) if velocity_covariance is not None else nan_cov,
                   int(reset_counter) & 0xFF, mavlink.MAV_ESTIMATOR_TYPE_VIO,
                   int(np.clip(quality, -1, 100)))
        self.odometry_sent += 1

    def send_landing_target(self, t: float, position_ned, q_ned):
        """LANDING_TARGET as PX4's precision landing reads it: position_valid, the target's
        absolute position in MAV_FRAME_LOCAL_NED, stamped on our clock (TIMESYNC maps it)."""
        p = [float(v) for v in position_ned]
        self._send(self.conn.mav.landing_target_send, int(max(t, 0.0) * 1e6), 0,
                   mavlink.MAV_FRAME_LOCAL_NED, 0.0, 0.0, 0.0, 0.0, 0.0, p[0], p[1], p[2],
                   [float(v) for v in q_ned], mavlink.LANDING_TARGET_TYPE_VISION_FIDUCIAL, 1)

    def read_param(self, name: str, timeout: float) -> float | None:
        """One PX4 parameter by name (PARAM_REQUEST_READ, asked twice), None if no answer."""
        deadline = time.monotonic() + timeout
        next_ask = 0.0
        while time.monotonic() < deadline:
            with self.lock:
                if name in self.params:
                    return self.params[name]
            if time.monotonic() >= next_ask:
                self._send(self.conn.mav.param_request_read_send, self.target_system,
                           self.target_component, name.encode(), -1)
                next_ask = time.monotonic() + timeout / 2
            time.sleep(0.01)
        return self.params.get(name)

    def send_system_time(self, t: float):
        self._send(self.conn.mav.system_time_send, 0, int(round(t * 1e3)) & 0xFFFFFFFF)

    def send_heartbeat(self):
        self._send(self.conn.mav.heartbeat_send, mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
                   mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE)

    def command(self, command: int, params=(), name: str = "") -> CommandHandle:
        """Queue a COMMAND_LONG; the receive thread sends, retries and resolves it."""
        params = tuple(float(p) for p in params) + (0.0,) * (7 - len(params))
        handle = CommandHandle(command=command, params=params, name=name or str(command))
        with self.lock:
            if command in self._commands:
                self._queued[command].append(handle)
            else:
                self._start_command(handle)
        return handle

    def _start_command(self, handle: CommandHandle):      # lock held
        self._commands[handle.command] = handle
        handle.t_first = self.now()
        self._transmit(handle)

    def _transmit(self, handle: CommandHandle):            # lock held
        self._send(self.conn.mav.command_long_send, self.target_system, self.target_component,
                   handle.command, handle.sends, *handle.params)
        handle.sends += 1
        handle.deadline = time.monotonic() + self.config.command_timeout_s

    def _finish_command(self, handle: CommandHandle, state: str, result=None):  # lock held
        handle.state, handle.result, handle.t_done = state, result, self.now()
        if state == "accepted":
            self._assume_effect(handle)
        self._commands.pop(handle.command, None)
        self.events.append((round(self.now(), 3), f"{handle.name}: {state}"
                            + (f" ({MAV_RESULT_NAMES.get(result, result)})"
                               if result not in (None, mavlink.MAV_RESULT_ACCEPTED) else "")))
        if self._queued[handle.command]:
            self._start_command(self._queued[handle.command].popleft())

    def _assume_effect(self, handle: CommandHandle):      # lock held
        """PX4 heartbeats at 1 Hz: take an accepted mode or arming change as done until the
        next heartbeat says otherwise, so that ARM can follow OFFBOARD without waiting."""
        tel, p = self.telemetry, handle.params
        if handle.command == mavlink.MAV_CMD_DO_SET_MODE:
            tel.custom_mode = px4_modes.encode(int(p[1]), int(p[2]))
            tel.mode = px4_modes.mode_name(tel.custom_mode)
        elif handle.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            tel.armed = p[0] > 0.5
        elif handle.command == mavlink.MAV_CMD_NAV_LAND:      # whatever its param2
            tel.mode = "land"
            tel.custom_mode = px4_modes.custom_mode_of(tel.mode)

    def pending_commands(self) -> frozenset:
        with self.lock:
            return frozenset(h.name for h in self._commands.values())

    def request_message_rates(self, rates_hz: dict):
        """MAV_CMD_SET_MESSAGE_INTERVAL for each message id (Hz)."""
        return [self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (msg_id, 1e6 / hz),
                             name=f"interval {msg_id} {hz:g} Hz")
                for msg_id, hz in rates_hz.items()]

    # ---- the receive thread --------------------------------------------------------------------
    def _run(self):
        next_heartbeat = next_timesync = time.monotonic()
        fd = self.conn.fd
        while self._running:
            mono = time.monotonic()
            if mono >= next_heartbeat:
                self.send_heartbeat()
                next_heartbeat = mono + 1.0
            if mono >= next_timesync and not self.lockstep and self.link_ok:
                self._send(self.conn.mav.timesync_send, 0, int(self.wall() * 1e9))
                next_timesync = mono + 1.0 / self.config.timesync_rate_hz
            self._service_commands(mono)
            self._check_link()
            wait = receive_wait(time.monotonic(), next_heartbeat, next_timesync,
                                self._link_deadline(), self.link_ok and not self.lockstep)
            try:
                readable, _, _ = select.select([fd], [], [], wait)
            except (OSError, ValueError):
                break                        # the socket was closed under us
            if readable:
                self._drain()

    def _drain(self):
        for _ in range(1000):
            try:
                msg = self.conn.recv_msg()
            except Exception:                # a malformed datagram: drop it, keep the link
                continue
            if msg is None:
                return
            try:
                self._handle(msg)
            except Exception as e:           # a message we cannot interpret is ignored
                self.event(f"ignored {msg.get_type()}: {e}")

    def _link_deadline(self) -> float:
        if not self.link_ok or self.lockstep:
            return time.monotonic() + 0.02
        age = self.now() - self.telemetry.heartbeat_time
        return time.monotonic() + self.config.link_timeout_s - age

    def _check_link(self):
        if self.link_ok and self.now() - self.telemetry.heartbeat_time > self.config.link_timeout_s:
            self.mark_lost(f"no autopilot heartbeat for {self.config.link_timeout_s:g} s")

    def _service_commands(self, mono: float):
        with self.lock:
            for handle in list(self._commands.values()):
                if mono < handle.deadline or not self.link_ok:
                    continue
                if handle.state == "in_progress" or handle.sends <= self.config.command_retries:
                    self._transmit(handle)
                else:
                    self._finish_command(handle, "no_ack")

    def _handle(self, msg):
        kind = msg.get_type()
        if kind == "BAD_DATA" or msg.get_srcSystem() != self.target_system:
            return
        arrival = self.now()
        self.last_rx_wall = time.monotonic()
        tel = self.telemetry
        if kind == "SYSTEM_TIME" and self.lockstep:
            with self._clock_changed:
                self.peer_time = max(self.peer_time, msg.time_boot_ms * 1e-3)
                self.peer_time_seen = True
                self._clock_changed.notify_all()
            return
        if kind == "TIMESYNC":
            self._timesync(msg)
            return
        if kind == "NAMED_VALUE_INT" and msg.name == LOCKSTEP_ANNOUNCE:
            self.lockstep_announced = True
            return
        if kind == "PARAM_VALUE":
            with self.lock:
                self.params[msg.param_id] = float(msg.param_value)
            return
        if msg.get_srcComponent() != self.target_component:
            return
        with self.lock:
            if kind == "HEARTBEAT":
                if msg.type in (mavlink.MAV_TYPE_GCS, mavlink.MAV_TYPE_ONBOARD_CONTROLLER):
                    return
                tel.heartbeat_time = arrival
                tel.armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
                tel.custom_mode = msg.custom_mode
                tel.mode = px4_modes.mode_name(msg.custom_mode)
                if not self.link_ok:
                    self.link_ok, self.link_up_time = True, arrival
                    self.events.append((round(arrival, 3), f"link up ({tel.mode})"))
            elif kind == "HIGHRES_IMU":
                tel.imu.append((self.to_ours(msg.time_usec * 1e-6, arrival),
                                np.array([msg.xacc, msg.yacc, msg.zacc]),
                                np.array([msg.xgyro, msg.ygyro, msg.zgyro])))
            elif kind == "ATTITUDE_QUATERNION":
                tel.attitude.append((self.to_ours(msg.time_boot_ms * 1e-3, arrival),
                                     np.array([msg.q1, msg.q2, msg.q3, msg.q4]),
                                     np.array([msg.rollspeed, msg.pitchspeed, msg.yawspeed])))
            elif kind == "LOCAL_POSITION_NED":
                tel.local_position.append((self.to_ours(msg.time_boot_ms * 1e-3, arrival),
                                           np.array([msg.x, msg.y, msg.z]),
                                           np.array([msg.vx, msg.vy, msg.vz])))
            elif kind == "ODOMETRY":
                self._odometry(msg, arrival)
            elif kind == "EXTENDED_SYS_STATE":
                tel.landed_state = msg.landed_state
            elif kind == "SYS_STATUS":
                if msg.voltage_battery != 0xFFFF:
                    tel.battery_v = msg.voltage_battery * 1e-3
            elif kind == "ACTUATOR_OUTPUT_STATUS":
                tel.actuators = (self.to_ours(msg.time_usec * 1e-6, arrival),
                                 np.array(msg.actuator[:max(msg.active, 4)][:4]))
            elif kind == "HIL_STATE_QUATERNION":
                self._truth(msg, arrival)
            elif kind == "DISTANCE_SENSOR":
                reading = distance_reading(msg)
                if reading is not None:
                    tel.distance.append((self.to_ours(msg.time_boot_ms * 1e-3, arrival),
                                         *reading, arrival))
            elif kind == "ALTITUDE":
                altitude = float(msg.altitude_local)
                tel.altitude.append((self.to_ours(msg.time_usec * 1e-6, arrival), altitude,
                                     bool(np.isfinite(altitude)), arrival))
            elif kind == "ESTIMATOR_STATUS":
                tel.estimator.append((self.to_ours(msg.time_usec * 1e-6, arrival), msg.flags,
                                      estimate_healthy(msg.flags), arrival))
            elif kind == "COMMAND_ACK":
                handle = self._commands.get(msg.command)
                if handle is None:
                    return
                if msg.result == mavlink.MAV_RESULT_IN_PROGRESS:
                    handle.state = "in_progress"
                    handle.deadline = time.monotonic() + 2 * self.config.command_timeout_s
                elif msg.result == mavlink.MAV_RESULT_ACCEPTED:
                    self._finish_command(handle, "accepted", msg.result)
                else:
                    self._finish_command(handle, "rejected", msg.result)

    def _odometry(self, msg, arrival):          # lock held
        if msg.frame_id not in (mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_LOCAL_FRD):
            return
        q = np.array(msg.q, dtype=float)
        v = np.array([msg.vx, msg.vy, msg.vz])
        if msg.child_frame_id == mavlink.MAV_FRAME_BODY_FRD:
            v = frames_ned.body_velocity_frd_to_ned(q, v)
        self.telemetry.odometry.append((self.to_ours(msg.time_usec * 1e-6, arrival),
                                        np.array([msg.x, msg.y, msg.z]), v, q,
                                        np.array([msg.rollspeed, msg.pitchspeed, msg.yawspeed])))

    def _truth(self, msg, arrival):             # lock held
        p_n = frames_ned.geodetic_to_ned(msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3, self.home)
        v_n = np.array([msg.vx, msg.vy, msg.vz]) * 1e-2
        state = frames_ned.ned_to_state(p_n, v_n, np.array(msg.attitude_quaternion),
                                        np.array([msg.rollspeed, msg.pitchspeed, msg.yawspeed]))
        self.telemetry.truth.append((self.to_ours(msg.time_usec * 1e-6, arrival), state))

    def _timesync(self, msg):
        now_ns = int(self.now() * 1e9)
        if msg.tc1 == 0:                        # the autopilot asks for our clock
            self._send(self.conn.mav.timesync_send, now_ns, msg.ts1)
            return
        rtt = (now_ns - msg.ts1) * 1e-9
        if self.lockstep or not 0.0 <= rtt < 1.0:
            return                              # not one of ours, or a stale answer
        offset = (msg.tc1 - (msg.ts1 + now_ns) / 2) * 1e-9
        with self.lock:
            self.timesync.append((rtt, offset))
            recent = self.timesync[-20:]
            # The offset of the quickest recent round trip: the least queueing in it.
            self.clock_offset = min(recent)[1]
