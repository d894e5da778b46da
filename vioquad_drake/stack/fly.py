"""Flying a scenario's diagram against a flight controller over MAVLink, in real time (or in
SITL lockstep on the peer's clock): connect (heartbeat, message rates, first telemetry), stream
idle setpoints for vehicle.mavlink.preflight_stream_s (PX4 accepts OFFBOARD only after a second
of them), then simulate the diagram at real-time rate 1.0, measuring the lag behind the wall
clock. Writes the outputs of `stack.simulate` (on hardware `true_state` is the autopilot's own
estimate) and DIR/fly.json: link, TIMESYNC latency, lag, setpoint rate and the interface's events.
"""

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from vioquad_drake.core.child_process import die_with_parent, from_a_lasting_thread
from vioquad_drake.core.errors import LinkError
from vioquad_drake.stack.simulate import SETTLE_AFTER_END_S, Progress

MAX_SETTLE_S = 8.0          # after the mission ends, wait at most this long for PX4 to disarm
PEER_STARTUP_S = 60.0       # --spawn-peer: the peer's own start-up, beside heartbeat_wait_s


def start_peer(scenario, link, out: Path):
    """tools/fake_px4.py for this scenario, sending to our udpin port."""
    from vioquad_drake.config.loader import ScenarioError
    from vioquad_drake.config.scenario import dump_scenario
    from vioquad_drake.hardware.mavlink_link import local_port
    port = local_port(link.conn)
    if not link.url.startswith("udpin:127.0.0.1:") or port is None:
        raise ScenarioError(f"--spawn-peer needs vehicle.mavlink.url udpin:127.0.0.1:PORT, got "
                            f"{link.url}")
    out.mkdir(parents=True, exist_ok=True)
    path = out / "peer_scenario.yaml"
    path.write_text(dump_scenario(scenario))
    # The packaged peer: the same from a checkout and from an installed wheel.
    command = [sys.executable, "-m", "vioquad_drake._data.tools.fake_px4", str(path),
               "--url", f"udpout:127.0.0.1:{port}", "--verbose", "--priority", "-10"]
    if scenario.vehicle.mavlink.lockstep:
        command.append("--lockstep")
    # It ends with us, however we end (core.child_process): a hard-killed `vioquad fly` left
    # its peer running, holding the port.
    with (out / "peer.log").open("w") as log:      # the child keeps its own descriptor
        return from_a_lasting_thread(lambda: subprocess.Popen(
            command, stdout=subprocess.DEVNULL, stderr=log, preexec_fn=die_with_parent),
            errors=(OSError,))


def message_rates(scenario) -> dict:
    from vioquad_drake.hardware.mavlink_link import mavlink
    rates = {mavlink.MAVLINK_MSG_ID_HIGHRES_IMU: scenario.sensors.imu.rate_hz,
             mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 100.0,
             mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 50.0,
             mavlink.MAVLINK_MSG_ID_ODOMETRY: 50.0,
             mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 10.0,
             mavlink.MAVLINK_MSG_ID_SYS_STATUS: 2.0,
             mavlink.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS: 50.0}
    if scenario.vehicle.mavlink.sitl:
        rates[mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION] = 100.0
    return rates


def wait_for_telemetry(link, timeout: float, need_truth: bool) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        with link.lock:
            t = link.telemetry
            ready = (len(t.attitude) > 0 and len(t.local_position) + len(t.odometry) > 0
                     and len(t.imu) > 0 and (len(t.truth) > 0 or not need_truth))
        if ready:
            return True
        if link.lockstep:           # the peer's clock only moves when we answer it
            link.send_system_time(link.now())
        time.sleep(0.01)
    return False


def preflight(link, config, lockstep: bool):
    """Idle setpoints (zero thrust, zero rates) for `preflight_stream_s` of the flight clock."""
    rate = config.setpoint_rate_hz
    t_end = link.now() + config.preflight_stream_s
    next_send = link.now()
    while link.now() < t_end and link.link_ok:
        if link.now() >= next_send:
            link.send_setpoint(link.now(), 0.0, (0.0, 0.0, 0.0))
            next_send += 1.0 / rate
        if lockstep:
            t = link.now()
            link.send_system_time(t)
            t_new = link.wait_lockstep(t, config.link_timeout_s)
            if t_new is None:
                link.mark_lost("lockstep: the peer's clock stopped")
            elif t_new - t > 0.25:
                raise LinkError(f"key 'vehicle.mavlink.lockstep': the autopilot's clock "
                                    f"jumped {t_new - t:.2f} s; it is not in lockstep (start "
                                    "tools/fake_px4.py with --lockstep)")
        else:
            time.sleep(min(max(next_send - link.now(), 0.0), 0.01))


def land_now(link, timeout: float = 2.0):
    """Ctrl-C in flight: ask PX4 to land before the setpoints stop."""
    from vioquad_drake.hardware.mavlink_link import mavlink
    if not (link.link_ok and link.telemetry.armed):
        return
    handle = link.command(mavlink.MAV_CMD_NAV_LAND, name="land (interrupted)")
    deadline = time.monotonic() + timeout
    while not handle.done and time.monotonic() < deadline:
        time.sleep(0.02)


def connect(link, scenario, startup_s: float = 0.0):
    """Heartbeat, stream rates and the first telemetry, or a LinkError saying what is missing.
    `startup_s`: extra time for a peer we just started (a Drake process takes a while)."""
    mc = scenario.vehicle.mavlink
    if not link.wait_link(mc.heartbeat_wait_s + startup_s):
        raise LinkError(f"no heartbeat from a flight controller at {link.url} within "
                        f"{mc.heartbeat_wait_s + startup_s:g} s")
    link.request_message_rates(message_rates(scenario))
    if not wait_for_telemetry(link, 5.0, need_truth=mc.sitl):
        raise LinkError(f"{link.url}: the autopilot sends no attitude/position/IMU"
                            + (" or HIL_STATE_QUATERNION" if mc.sitl else "")
                            + " (check the MAVLink stream rates)")
    if link.telemetry.armed:
        raise LinkError("the vehicle is already armed: disarm it before `vioquad fly`")
    check_lockstep_protocol(link, mc.lockstep)
    if not mc.lockstep:
        check_handover_budget(link, mc)


def check_handover_budget(link, mc):
    """The stall handover must come before PX4's own offboard-loss failsafe."""
    loss_t = link.read_param("COM_OF_LOSS_T", 2.0)
    if loss_t is None:
        link.event("PX4's COM_OF_LOSS_T could not be read: check it is above "
                   f"vehicle.mavlink.stall_handover_s ({mc.stall_handover_s:g} s)")
    elif not mc.stall_handover_s < loss_t:
        raise LinkError(f"key 'vehicle.mavlink.stall_handover_s': {mc.stall_handover_s:g} s is not "
                        f"below PX4's COM_OF_LOSS_T ({loss_t:g} s): PX4's failsafe would act "
                        "first; lower it or raise COM_OF_LOSS_T")


def check_lockstep_protocol(link, lockstep: bool, wait_s: float = 3.0):
    """Lockstep only with a peer that announces the project's protocol, and real time only
    with one that does not (a lockstep peer would wait for answers real time never sends)."""
    deadline = time.monotonic() + wait_s
    while lockstep and not link.lockstep_announced and time.monotonic() < deadline:
        if link.lockstep:
            link.send_system_time(link.now())
        time.sleep(0.02)
    if lockstep and not link.lockstep_announced:
        raise LinkError(f"key 'vehicle.mavlink.lockstep': the autopilot at {link.url} does not "
                        "announce the project's lockstep protocol (tools/fake_px4.py --lockstep "
                        "does; PX4 SITL never offers lockstep to an offboard client: fly it "
                        "with vehicle.mavlink.lockstep false, on its clock through TIMESYNC)")
    if not lockstep and link.lockstep_announced:
        raise LinkError(f"key 'vehicle.mavlink.lockstep': the peer at {link.url} runs the "
                        "project's lockstep protocol: set vehicle.mavlink.lockstep true, or "
                        "start it without --lockstep")


def busy_stall(seconds: float):
    """An injected stall of the diagram's thread: busy (holding the GIL as a slow Python step
    would), not asleep."""
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        pass


def skip_ahead(simulator, t_to: float):
    """Drop the diagram's stale work: move its clock to `t_to` without running the periodic
    events in between (the next ones latch the newest telemetry); continuous state is kept."""
    from pydrake.systems.analysis import InitializeParams
    simulator.get_mutable_context().SetTime(t_to)
    simulator.Initialize(InitializeParams(suppress_initialization_events=True))


STEP_S = 0.02               # real time: the diagram advances in steps this long


def advance(simulator, built, link, scenario, progress: bool, stall=None):
    """The run: real time (skip-ahead when behind, lag measured), or lockstep on the peer's
    clock; until the duration, the mission's end (and PX4's disarm), or a lost link.
    `stall`: (diagram time, seconds) of one injected stall. Returns (t, wall s, lags, skips)."""
    from vioquad_drake.core.port_types import MODES
    mc = scenario.vehicle.mavlink
    core = built.systems["mavlink"]
    context = simulator.get_mutable_context()
    bar = Progress(scenario.duration, progress)
    terminal = {MODES.index("landed"), MODES.index("aborted")}
    mode_port, ended_at, t, lags, skips, printed = built.ports["mode"], None, 0.0, [], [], 0
    wall_start = time.perf_counter()
    while t < scenario.duration - 1e-9:
        if mc.lockstep:
            link.send_system_time(core.epoch + t)      # we are at t: the peer may step
            peer_t = link.wait_lockstep(core.epoch + t, mc.link_timeout_s)
            if peer_t is None:
                link.mark_lost("lockstep: the peer's clock stopped")
                break
            t = min(peer_t - core.epoch, scenario.duration)
            simulator.AdvanceTo(t)
        else:
            behind = link.now() - core.epoch - t
            if behind > mc.skip_ahead_s:
                t_to = min(link.now() - core.epoch, scenario.duration)
                skips.append((round(t, 3), round(t_to - t, 3)))
                link.event(f"the diagram fell {t_to - t:.2f} s behind real time: skipped ahead")
                skip_ahead(simulator, t_to)
                t = t_to
            t_next = min(t + STEP_S, scenario.duration)
            ahead = t_next - (link.now() - core.epoch)
            if ahead > 0:
                time.sleep(ahead)                      # pace to the wall clock
            simulator.AdvanceTo(t_next)
            t = t_next
            if stall is not None and t >= stall[0]:
                link.event(f"injected stall of {stall[1]:g} s")
                busy_stall(stall[1])
                stall = None
            lags.append(link.now() - core.epoch - t)
        bar.update(t)
        printed = _print_events(link, printed, progress)
        if (not mc.lockstep and not link.link_ok and link.link_lost_time is not None
                and link.now() - link.link_lost_time > 1.0):
            break                                      # PX4's failsafe has the vehicle now
        if mode_port is not None:
            mode = int(mode_port.Eval(mode_port.get_system().GetMyContextFromRoot(context))[0])
            if mode in terminal and ended_at is None:
                ended_at = t
            if ended_at is not None and t >= ended_at + SETTLE_AFTER_END_S and (
                    not link.telemetry.armed or t >= ended_at + MAX_SETTLE_S):
                break
    wall = time.perf_counter() - wall_start
    bar.update(t, force=True)
    bar.done()
    return t, wall, lags, skips


def fly(scenario, out: Path, spawn_peer: bool = False, meshcat=None, progress: bool = True,
        link=None, stall=None):
    """Connect, fly and write the outputs of one run; returns (summary, fly report). `link`: an
    already started MavlinkLink to use (and close) instead of opening the scenario's URL;
    `stall`: (diagram time, seconds) of one injected stall of the diagram (real time)."""
    from pydrake.common import RandomGenerator
    from pydrake.systems.analysis import Simulator

    from vioquad_drake.config.loader import ScenarioError
    from vioquad_drake.hardware.mavlink_link import MavlinkLink
    from vioquad_drake.hardware.setpoint_sender import SetpointSender
    from vioquad_drake.outputs.run_outputs import write_outputs
    from vioquad_drake.stack.build import build_diagram

    mc = scenario.vehicle.mavlink
    if mc.lockstep and not mc.sitl:
        raise ScenarioError("key 'vehicle.mavlink.lockstep': needs vehicle.mavlink.sitl: true "
                            "(only a simulator can run in lockstep)")
    if not mc.lockstep and not mc.skip_ahead_s < mc.setpoint_timeout_s < mc.stall_handover_s:
        raise ScenarioError(
            f"keys 'vehicle.mavlink.skip_ahead_s' ({mc.skip_ahead_s:g}), 'setpoint_timeout_s' "
            f"({mc.setpoint_timeout_s:g}), 'stall_handover_s' ({mc.stall_handover_s:g}): "
            "need skip_ahead_s < setpoint_timeout_s < stall_handover_s")
    link = link if link is not None else MavlinkLink(mc, lockstep=mc.lockstep).start()
    peer = start_peer(scenario, link, out) if spawn_peer else None
    try:
        connect(link, scenario, PEER_STARTUP_S if peer is not None else 0.0)
        built = build_diagram(scenario, meshcat=meshcat, link=link)
        core = built.systems["mavlink"]
        simulator = Simulator(built.diagram)
        simulator.set_target_realtime_rate(0.0)      # lockstep: the peer's clock; else ours
        context = simulator.get_mutable_context()
        built.diagram.SetRandomContext(context, RandomGenerator(scenario.seed))
        preflight(link, mc, mc.lockstep)
        if not mc.lockstep:     # from here the stream comes from the sender's thread
            sys.setswitchinterval(0.001)   # the diagram's thread yields the GIL sooner
            link.sender = SetpointSender(link, mc)
            link.sender.offer(link.now(), (0.0, (0.0, 0.0, 0.0)))
            link.sender.start()
        core.epoch = link.now()
        simulator.Initialize()
        try:
            t, wall, lags, skips = advance(simulator, built, link, scenario, progress, stall)
        except KeyboardInterrupt:
            land_now(link)
            raise
    finally:
        if link.sender is not None:
            link.sender.stop()
        link.close()
        if peer is not None:
            peer.terminate()
            peer.wait(timeout=10)
    summary = write_outputs(built, context, scenario, out, wall)
    from vioquad_drake.hardware.setpoint_sender import setpoint_stream_figures
    sent = np.array(link.setpoint_times)
    report = {
        "url": link.url, "lockstep": mc.lockstep, "sitl": mc.sitl,
        "truth": "HIL_STATE_QUATERNION" if mc.sitl else "fcu_state (no ground truth on hardware)",
        "latency_ms": None if link.latency_s() is None else link.latency_s() * 1e3,
        "timesync_samples": len(link.timesync), "clock_offset_s": link.clock_offset,
        "epoch_s": core.epoch, "sim_time_s": t,
        "lag_max_s": float(np.max(lags)) if lags else None,
        "lag_p95_s": float(np.percentile(lags, 95)) if lags else None,
        "lag_final_s": float(lags[-1]) if lags else None,
        "skips": skips, "handovers": [] if link.sender is None else link.sender.handovers,
        "setpoints_sent": len(sent), **setpoint_stream_figures(sent),
        "odometry_sent": link.odometry_sent, "link_lost_at": link.link_lost_time,
        "events": link.events, "policy_events": core.events,
    }
    (out / "fly.json").write_text(json.dumps(report, indent=2) + "\n")
    return summary, report


def _print_events(link, printed: int, progress: bool) -> int:
    events = list(link.events)
    if progress:
        for t, text in events[printed:]:
            print(f"\r[mavlink {t:8.2f}] {text}" + " " * 20, file=sys.stderr)
    return len(events)
