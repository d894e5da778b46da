#!/usr/bin/env python3
"""A PX4-semantics MAVLink peer on 127.0.0.1 that flies the Drake SimVehicle behind UDP: what
`vioquad fly` and the tests fly against where no PX4 SITL can run.

    python tools/fake_px4.py SCENARIO [--url udpout:127.0.0.1:14540] [--lockstep] [--duration S]
    python -m vioquad_drake._data.tools.fake_px4 SCENARIO ...   (the installed copy)

Like PX4 SITL it sends from its own port to the offboard API port (udpout to the interface's
udpin). It heartbeats with PX4's custom_mode, answers COMMAND_LONGs with COMMAND_ACKs, applies
SET_ATTITUDE_TARGET body rates + thrust (through the inverse thrust map) only when armed in
OFFBOARD, and streams HIGHRES_IMU, ATTITUDE_QUATERNION, LOCAL_POSITION_NED, ODOMETRY,
EXTENDED_SYS_STATE, SYS_STATUS, ACTUATOR_OUTPUT_STATUS, ATTITUDE_TARGET, TIMESYNC, and from
the scenario's simulated barometer and rangefinder (sensors.barometer, sensors.rangefinder,
with their noise) ALTITUDE and a downward DISTANCE_SENSOR (10 Hz each, PX4's onboard profile;
DISTANCE_SENSOR as PX4 forwards a reading: cm, an invalid one with signal_quality 1),
ESTIMATOR_STATUS (1 Hz; `estimate_healthy` False: no horizontal aiding) and, as PX4 SITL does,
the ground truth as HIL_STATE_QUATERNION (lat/lon about a home at W's origin); those from its
sensors and estimate are tools/fake_px4_telemetry.py's. The peer has no EKF: its
LOCAL_POSITION_NED is exact, its ALTITUDE's altitude_local the barometer's (PX4's default
height reference, EKF2_HGT_REF baro). The rules are tools/px4_commander.py's.
Rates follow MAV_CMD_SET_MESSAGE_INTERVAL.

Lockstep (--lockstep): tools/fake_px4_lockstep.py.
"""

import argparse
import copy
import dataclasses
import math
import os
import select
import struct
import sys
import threading
import time

import numpy as np

from vioquad_drake.hardware import frames_ned
from vioquad_drake.control.geometric_controller import GeometricGains
from vioquad_drake.hardware.mavlink_link import LOCKSTEP_ANNOUNCE, mavlink, open_connection
from vioquad_drake.hardware.setpoint_sender import setpoint_stream_figures
from vioquad_drake.core.rotations import quat_to_rotation
from vioquad_drake.hardware.thrust_map import ThrustMap
from vioquad_drake._data.tools.px4_commander import Commander, Px4Params
from vioquad_drake._data.tools.fake_px4_lockstep import LockstepPeer
from vioquad_drake._data.tools.fake_px4_telemetry import (
    imu_frd, peer_sensors, send_altitude, send_distance_sensor, send_estimator_status)

R = mavlink
STREAMS = {   # message id -> default rate (Hz), about PX4's onboard profile
    R.MAVLINK_MSG_ID_HEARTBEAT: 1.0, R.MAVLINK_MSG_ID_SYS_STATUS: 2.0,
    R.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 5.0, R.MAVLINK_MSG_ID_HIGHRES_IMU: 50.0,
    R.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 50.0, R.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 30.0,
    R.MAVLINK_MSG_ID_ODOMETRY: 30.0, R.MAVLINK_MSG_ID_HIL_STATE_QUATERNION: 50.0,
    R.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS: 10.0, R.MAVLINK_MSG_ID_ATTITUDE_TARGET: 10.0,
    R.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0, R.MAVLINK_MSG_ID_TIMESYNC: 1.0,
    R.MAVLINK_MSG_ID_ALTITUDE: 10.0, R.MAVLINK_MSG_ID_DISTANCE_SENSOR: 10.0,
    R.MAVLINK_MSG_ID_ESTIMATOR_STATUS: 1.0,
}
NAN21 = [float("nan")] + [0.0] * 20


class FakePx4(LockstepPeer):
    """The peer. `run()` in the caller's thread, or `start()` / `stop()` in a thread of its own.
    Attributes the tests read: `commander` (mode, armed, log), `commands` (t, command,
    confirmation, result), `truth` (t, 13-state), `odometry_in`, `ev_in` (external vision as EKF2
    would get it), `setpoints_in`. Tests set `estimate_healthy` to make ESTIMATOR_STATUS report
    an estimate without horizontal aiding."""

    def __init__(self, scenario, url="udpout:127.0.0.1:14540", lockstep=False, tick=0.004,
                 sync=0.01, lockstep_timeout=10.0, params=None, drop_commands=0, battery_v=16.2,
                 battery_drain_v_per_s=0.0, system_id=1, verbose=False, estimate_healthy=True):
        from pydrake.systems.analysis import Simulator
        from vioquad_drake.vehicle.sim_vehicle import SimVehicle
        from pydrake.common import RandomGenerator
        sim_scenario = copy.deepcopy(scenario)
        sim_scenario.vehicle.kind = "sim"
        # Physics at the peer's tick (PX4 SITL's 250 Hz), not finer: the peer must keep real
        # time on a loaded machine, as an autopilot with a CPU of its own would.
        sim_scenario.vehicle.time_step = max(sim_scenario.vehicle.time_step, tick)
        self.vehicle = SimVehicle(sim_scenario.vehicle, sim_scenario.world, sim_scenario.pad,
                                  sensors=peer_sensors(sim_scenario.sensors),
                                  faults=sim_scenario.faults, seed=sim_scenario.seed)
        self.simulator = Simulator(self.vehicle)
        self.context = self.simulator.get_mutable_context()
        self.vehicle.SetRandomContext(self.context, RandomGenerator(scenario.seed + 7))
        self.has_imu = self.vehicle.HasOutputPort("imu")
        self.rangefinder_config = scenario.sensors.rangefinder
        self.plant_context = self.vehicle.plant.GetMyContextFromRoot(self.context)
        self.control_port = self.vehicle.GetInputPort("control")
        self.command_port = self.vehicle.GetInputPort("vehicle_command")
        self.control_port.FixValue(self.context, np.zeros(4))
        self.command_port.FixValue(self.context, np.zeros(3))
        self.simulator.Initialize()
        self.params = self.vehicle.params
        vc = scenario.vehicle
        self.spawn = np.array([vc.initial_position[0], vc.initial_position[1],
                               vc.initial_position[2] if len(vc.initial_position) == 3
                               else self.params.rest_height])
        gains = GeometricGains.from_config(scenario.controller.geometric, self.params.tau_max)
        self.commander = Commander(params or Px4Params(), ThrustMap(vc.mavlink.thrust_map), gains,
                                   self.params.rest_height)
        self.lockstep, self.tick, self.lockstep_timeout = lockstep, tick, lockstep_timeout
        self.sync_every = max(1, int(round(sync / tick)))
        self.system_id = system_id
        self.conn = open_connection(url, system_id, 1)
        self.drop_commands = drop_commands
        self.battery = (battery_v, battery_drain_v_per_s)
        self.estimate_healthy = estimate_healthy
        self.verbose = verbose
        self.rates = dict(STREAMS)
        self.next_send = {k: 0.0 for k in STREAMS}
        self.t = 0.0
        self.ticks = 0
        self.commands, self.truth, self.odometry_in = [], [], []
        self.ev_in = []                   # external vision as EKF2 receives it
        self.setpoints_in = 0
        self.setpoint_times = []          # on the peer's clock (simulated time in lockstep)
        self._armed_at = None
        self.onboard_time = None          # the interface's SYSTEM_TIME (lockstep)
        self.onboard_time_wall = -math.inf
        self.onboard_rx_wall = time.monotonic()     # any message from the interface
        self.free_running = False
        self._free_since = 0.0                      # wall time the peer last went free
        self._running = False
        self._thread = None
        self._anchor = None               # wall time at peer time 0 (real time)
        self.last_accel = np.array([0.0, 0.0, 0.0])

    # ---- lifecycle ------------------------------------------------------------------------
    def start(self):
        self._running = True
        self._thread = threading.Thread(target=self.run, name="fake-px4", daemon=True)
        self._thread.start()
        return self

    def stop(self):
        self._running = False
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        self.conn.close()

    def say(self, text):
        if self.verbose:
            print(f"[fake_px4 {self.t:8.3f}] {text}", file=sys.stderr, flush=True)

    def run(self, duration=math.inf):
        self._running = True
        if self.lockstep:
            self._await_first_contact()
        self._anchor = time.monotonic() - self.t
        logged = 0
        while self._running and self.t < duration:
            self._receive(0.0)
            state = self.true_state()
            control, command = self.commander.step(self.t, state, 0.0, self.tick)
            self.control_port.FixValue(self.context, control)
            self.command_port.FixValue(self.context, command)
            self.simulator.AdvanceTo(self.t + self.tick)
            self.t = self.context.get_time()
            self.ticks += 1
            self._telemetry()
            for entry in self.commander.log[logged:]:
                self.say(entry[1])
                self._stream_report(entry)
            logged = len(self.commander.log)
            if self.lockstep and self.ticks % self.sync_every == 0:
                self._send_msg(self.conn.mav.system_time_send, int(time.time() * 1e6),
                               int(round(self.t * 1e3)))
                self._await_sync()
            else:
                self._pace()

    def _stream_report(self, entry):
        """At each disarm, the setpoint stream over the armed time, on PX4's clock."""
        t, text = entry
        if text == "armed":
            self._armed_at = t
        elif text.startswith("disarmed") and self._armed_at is not None:
            sent = np.asarray(self.setpoint_times)
            sent = sent[(sent >= self._armed_at) & (sent <= t)]
            s = setpoint_stream_figures(sent)
            if s["setpoint_rate_hz"] is not None:
                self.say(f"setpoints while armed ({t - self._armed_at:.2f} s on PX4's clock): "
                         f"{len(sent)}, {s['setpoint_rate_hz']:.1f} Hz mean, "
                         f"{s['setpoint_rate_min_1s_hz'] or 0:.0f} in the fewest 1 s, "
                         f"largest gap {s['setpoint_gap_max_s']:.3f} s")
            self._armed_at = None

    # ---- receiving -----------------------------------------------------------------------------
    def _receive(self, timeout: float):
        try:
            readable, _, _ = select.select([self.conn.fd], [], [], max(timeout, 0.0))
        except (OSError, ValueError):
            return
        if not readable:
            return
        for _ in range(2000):
            try:
                msg = self.conn.recv_msg()
            except Exception:
                continue                       # garbage: drop it
            if msg is None:
                return
            try:
                self._handle(msg)
            except Exception as e:
                self.say(f"ignored {msg.get_type()}: {e}")

    def _handle(self, msg):
        kind = msg.get_type()
        if kind == "BAD_DATA":
            return
        t = self.t
        if msg.get_srcComponent() != 1:
            self.onboard_rx_wall = time.monotonic()
        if kind == "SET_ATTITUDE_TARGET" and msg.target_system == self.system_id:
            self.setpoints_in += 1
            self.setpoint_times.append(t)
            self.commander.on_setpoint(t, msg.type_mask, msg.thrust, [
                msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate])
        elif kind == "COMMAND_LONG" and msg.target_system in (0, self.system_id):
            if self.drop_commands > 0:
                self.drop_commands -= 1
                self.commands.append((t, msg.command, msg.confirmation, None))
                return
            if msg.command == R.MAV_CMD_SET_MESSAGE_INTERVAL:
                result = self._set_interval(int(msg.param1), msg.param2)
            else:
                self.commander.local_position_ok = self.estimate_healthy   # as EKF2's flags
                result = self.commander.handle_command(t, msg)
            self.commands.append((t, msg.command, msg.confirmation, result))
            self._send_msg(self.conn.mav.command_ack_send, msg.command, result, 0, 0,
                           msg.get_srcSystem(), msg.get_srcComponent())
        elif kind == "TIMESYNC" and msg.tc1 == 0:
            self._send_msg(self.conn.mav.timesync_send, int(self.clock() * 1e9), msg.ts1)
        elif kind == "SYSTEM_TIME" and msg.get_srcComponent() != 1:
            self.onboard_time = msg.time_boot_ms
            self.onboard_time_wall = time.monotonic()
        elif kind == "LANDING_TARGET":
            self._landing_target(t, msg)
        elif kind == "PARAM_REQUEST_READ" and msg.target_system == self.system_id:
            self._param_value(msg.param_id)
        elif kind == "ODOMETRY":
            self.odometry_in.append((t, msg))
            del self.odometry_in[:-200]
            self._external_vision(t, msg)

    def _external_vision(self, t, msg):
        """ODOMETRY as PX4's mavlink receiver turns it into EKF2's external vision: the
        diagonals of the pose covariance (x y z at 0, 6, 11 of the upper triangle; roll pitch
        yaw at 15, 18, 20), a BODY_FRD velocity and its covariance rotated into the local
        frame by the message's attitude, quality and reset_counter passed on; EKF2 drops a
        sample below EKF2_EV_QMIN and restarts its EV fusion when reset_counter changes."""
        if msg.frame_id not in (R.MAV_FRAME_LOCAL_NED, R.MAV_FRAME_LOCAL_FRD):
            return
        pose = np.array(msg.pose_covariance, dtype=float)
        vel = np.array(msg.velocity_covariance, dtype=float)
        q = np.array(msg.q, dtype=float)
        R_local_body = quat_to_rotation(q)
        v = np.array([msg.vx, msg.vy, msg.vz])
        cov_v = np.full((3, 3), np.nan)
        if not np.isnan(vel[0]):
            cov_v = np.array([[vel[0], vel[1], vel[2]], [vel[1], vel[6], vel[7]],
                              [vel[2], vel[7], vel[11]]])
        if msg.child_frame_id == R.MAV_FRAME_BODY_FRD:
            v, cov_v = R_local_body @ v, R_local_body @ cov_v @ R_local_body.T
        sample = {"t": t, "position": np.array([msg.x, msg.y, msg.z]),
                  "position_variance": pose[[0, 6, 11]] if not np.isnan(pose[0]) else
                  np.full(3, np.nan),
                  "orientation_variance": pose[[15, 18, 20]] if not np.isnan(pose[0]) else
                  np.full(3, np.nan),
                  "velocity": v, "velocity_variance": np.diag(cov_v).copy(),
                  "quality": msg.quality, "reset_counter": msg.reset_counter,
                  "fused": msg.quality >= self.commander.p.EKF2_EV_QMIN}
        if self.ev_in and msg.reset_counter != self.ev_in[-1]["reset_counter"]:
            self.say(f"EV reset (reset_counter {msg.reset_counter})")
        self.ev_in.append(sample)
        del self.ev_in[:-200]

    def _landing_target(self, t, msg):
        """PX4's receiver: a position in MAV_FRAME_LOCAL_NED is the target's absolute position
        (landing_target_pose); another frame is refused with a message."""
        if not msg.position_valid:
            return                              # angles only (IR-LOCK): not modelled
        if msg.frame != R.MAV_FRAME_LOCAL_NED:
            self.say(f"landing target: coordinate frame {msg.frame} unsupported")
            return
        p_W = frames_ned.ned_to_enu([msg.x, msg.y, msg.z]) + self.spawn
        self.commander.on_landing_target(t, p_W)

    def _param_value(self, name: str):
        """PX4 answers a read of a known parameter with PARAM_VALUE; an unknown one silently."""
        names = [f.name for f in dataclasses.fields(self.commander.p) if f.name.isupper()]
        if name not in names:
            return
        value = getattr(self.commander.p, name)
        if isinstance(value, int):     # PX4 sends INT32 parameters byte-wise in the float
            kind, value = R.MAV_PARAM_TYPE_INT32, struct.unpack("<f", struct.pack("<i", value))[0]
        else:
            kind = R.MAV_PARAM_TYPE_REAL32
        self._send_msg(self.conn.mav.param_value_send, name.encode(), float(value), kind,
                       len(names), names.index(name))

    def _set_interval(self, msg_id: int, interval_us: float) -> int:
        if msg_id not in STREAMS:
            return R.MAV_RESULT_UNSUPPORTED
        self.rates[msg_id] = (STREAMS[msg_id] if interval_us == 0 else
                              0.0 if interval_us < 0 else 1e6 / interval_us)
        return R.MAV_RESULT_ACCEPTED

    # ---- sending ---------------------------------------------------------------------------------
    def _send_msg(self, fn, *args):
        try:
            fn(*args)
        except OSError:
            pass

    def true_state(self) -> np.ndarray:
        return self.vehicle.GetOutputPort("true_state").Eval(self.context)

    def _telemetry(self):
        t, state = self.t, self.true_state()
        self.truth.append((t, state.copy()))
        del self.truth[:-20000]
        due = [k for k, hz in self.rates.items() if hz > 0 and t >= self.next_send[k] - 1e-9]
        if not due:
            return
        ned = frames_ned.state_to_ned(state)
        local = frames_ned.state_to_ned(np.concatenate([state[0:3] - self.spawn, state[3:13]]))
        mav, c = self.conn.mav, self.commander
        t_us, t_ms = int(t * 1e6), int(t * 1e3)
        for k in due:
            self.next_send[k] = max(self.next_send[k] + 1.0 / self.rates[k], t)
            if k == R.MAVLINK_MSG_ID_HEARTBEAT:
                self._send_heartbeat()
            elif k == R.MAVLINK_MSG_ID_HIGHRES_IMU:
                accel, gyro = imu_frd(self, state)
                self._send_msg(mav.highres_imu_send, t_us, *accel, *gyro, 0.0, 0.0, 0.0,
                               1013.25, 0.0, 0.0, 20.0, 0x3F, 0)
            elif k == R.MAVLINK_MSG_ID_ATTITUDE_QUATERNION:
                self._send_msg(mav.attitude_quaternion_send, t_ms, *ned.quaternion, *ned.rates,
                               [0.0, 0.0, 0.0, 0.0])
            elif k == R.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
                self._send_msg(mav.local_position_ned_send, t_ms, *local.position, *local.velocity)
            elif k == R.MAVLINK_MSG_ID_ODOMETRY:
                self._send_msg(mav.odometry_send, t_us, R.MAV_FRAME_LOCAL_NED, R.MAV_FRAME_BODY_FRD,
                               *local.position, list(local.quaternion), *local.velocity_body(),
                               *local.rates, NAN21, NAN21, 0, R.MAV_ESTIMATOR_TYPE_AUTOPILOT, 100)
            elif k == R.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
                self._send_msg(mav.extended_sys_state_send, 0, c.landed_state())
            elif k == R.MAVLINK_MSG_ID_SYS_STATUS:
                v0, drain = self.battery
                volts = v0 - drain * t
                self._send_msg(mav.sys_status_send, 0, 0, 0, 200, int(volts * 1e3), -1,
                               int(np.clip((volts - 14.0) / 2.8 * 100, 0, 100)),
                               0, 0, 0, 0, 0, 0, 0, 0, 0)
            elif k == R.MAVLINK_MSG_ID_HIL_STATE_QUATERNION:
                lat, lon, alt = frames_ned.ned_to_geodetic(ned.position)
                v_cm = np.clip(np.round(ned.velocity * 100), -32768, 32767).astype(int)
                acc_mg = np.clip(np.round(self.last_accel / 9.80665 * 1000), -32768, 32767)
                self._send_msg(mav.hil_state_quaternion_send, t_us, list(ned.quaternion),
                               *ned.rates, int(round(lat * 1e7)), int(round(lon * 1e7)),
                               int(round(alt * 1e3)), *[int(v) for v in v_cm], 0,
                               int(np.linalg.norm(ned.velocity) * 100),
                               *[int(a) for a in acc_mg])
            elif k == R.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS:
                thrusts = self.vehicle.GetOutputPort("rotor_thrusts").Eval(self.context)
                outputs = list(thrusts / self.params.max_rotor_thrust) + [0.0] * 28
                self._send_msg(mav.actuator_output_status_send, t_us, 4, outputs)
            elif k == R.MAVLINK_MSG_ID_ATTITUDE_TARGET and c.setpoint is not None:
                _, thrust, rates = c.setpoint
                self._send_msg(mav.attitude_target_send, t_ms, 128, [1.0, 0, 0, 0], *rates, thrust)
            elif k == R.MAVLINK_MSG_ID_SYSTEM_TIME and not self.lockstep:
                self._send_msg(mav.system_time_send, int(time.time() * 1e6), t_ms)
            elif k == R.MAVLINK_MSG_ID_TIMESYNC:
                self._send_msg(mav.timesync_send, 0, int(self.clock() * 1e9))
            elif k == R.MAVLINK_MSG_ID_DISTANCE_SENSOR:
                send_distance_sensor(self, t_ms)
            elif k == R.MAVLINK_MSG_ID_ALTITUDE:
                send_altitude(self, t_us, state)
            elif k == R.MAVLINK_MSG_ID_ESTIMATOR_STATUS:
                send_estimator_status(self, t_us)

    def _send_heartbeat(self):
        if self.lockstep:          # the lockstep protocol is ours: say so with every heartbeat
            self._send_msg(self.conn.mav.named_value_int_send, int(self.t * 1e3) & 0xFFFFFFFF,
                           LOCKSTEP_ANNOUNCE.encode(), 1)
        c = self.commander
        base = R.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if c.armed:
            base |= R.MAV_MODE_FLAG_SAFETY_ARMED
        status = R.MAV_STATE_ACTIVE if c.armed else R.MAV_STATE_STANDBY
        self._send_msg(self.conn.mav.heartbeat_send, R.MAV_TYPE_QUADROTOR, R.MAV_AUTOPILOT_PX4,
                       base, c.custom_mode, status)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("scenario", help="scenario YAML (vehicle, world and thrust map), or a "
                        "packaged scenario's name")
    parser.add_argument("--url", default="udpout:127.0.0.1:14540")
    parser.add_argument("--lockstep", action="store_true")
    parser.add_argument("--sync", type=float, default=0.01, help="lockstep period, s")
    parser.add_argument("--lockstep-timeout", type=float, default=10.0)
    parser.add_argument("--duration", type=float, default=math.inf, help="simulated seconds")
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    parser.add_argument("--fail-act-t", type=float, default=5.0, help="COM_FAIL_ACT_T, s")
    parser.add_argument("--of-loss-t", type=float, default=1.0, help="COM_OF_LOSS_T, s")
    parser.add_argument("--verbose", action="store_true")
    parser.add_argument("--priority", type=int, help="nice value for this process (negative "
                        "needs root): the peer stands in for a flight controller with a CPU of "
                        "its own, so that load beside the interface does not slow it")
    args = parser.parse_args(argv)
    if args.priority is not None:
        try:
            os.setpriority(os.PRIO_PROCESS, 0, args.priority)
        except OSError as e:
            print(f"[fake_px4] cannot set priority {args.priority} ({e}): the peer shares the "
                  "CPU with the interface", file=sys.stderr, flush=True)
    from vioquad_drake.config.scenario import load_scenario
    scenario = load_scenario(args.scenario, args.overrides)
    peer = FakePx4(scenario, url=args.url, lockstep=args.lockstep, sync=args.sync,
                   lockstep_timeout=args.lockstep_timeout,
                   params=Px4Params(COM_FAIL_ACT_T=args.fail_act_t, COM_OF_LOSS_T=args.of_loss_t),
                   verbose=args.verbose)
    peer.say(f"PX4 peer on {args.url}{' (lockstep)' if args.lockstep else ''}")
    try:
        peer.run(args.duration)
    except KeyboardInterrupt:
        pass
    finally:
        peer.conn.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
