"""MavlinkVehicle: the offboard policy's sequences (pure), telemetry into the project's frames,
and `vioquad fly diagrams/hardware_hover.yaml` against the PX4-semantics peer."""

import dataclasses

import numpy as np
import pytest

from vioquad_drake.config.scenario import MavlinkConfig
from vioquad_drake.core.port_types import GRAVITY
from vioquad_drake.hardware.mavlink_link import Telemetry
from vioquad_drake.hardware.mavlink_vehicle import (_FCU, _GEAR, _IMU, _TRUTH, LatchConfig,
                                                    latch_telemetry)
from vioquad_drake.hardware.offboard_policy import AutopilotView, PolicyState, policy_step

from tests.px4_peer_harness import hover_scenario

CFG = MavlinkConfig()
HOVER = np.array([GRAVITY, 0.0, 0.0, 0.0])
ARM_OFFBOARD, MOTORS_OFF = [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]


def view(now, **kw):
    values = dict(now=now, link_ok=True, armed=False, mode="hold", landed=True, battery_v=16.0,
                  streaming_for=5.0, pending=frozenset())
    values.update(kw)
    values["pending"] = frozenset(values["pending"])
    return AutopilotView(**values)


def step(state, v, command, control=HOVER, control_time=None, config=CFG):
    return policy_step(state, v, command, control, v.now if control_time is None else control_time,
                       config)


def flying_state():
    s, _ = step(PolicyState(), view(0.0), ARM_OFFBOARD)
    s, _ = step(s, view(0.02, mode="offboard", armed=True), ARM_OFFBOARD)
    assert s.phase == "flying"
    return s


def test_offboard_only_after_a_second_of_streaming_then_arm():
    s, out = step(PolicyState(), view(0.0, streaming_for=0.3), ARM_OFFBOARD)
    assert out.requests == [] and out.setpoint is not None and s.phase == "entering"
    s, out = step(s, view(0.7, streaming_for=1.0), ARM_OFFBOARD)
    assert out.requests == ["offboard"]
    s, out = step(s, view(0.72, streaming_for=1.02, pending={"offboard"}), ARM_OFFBOARD)
    assert out.requests == []
    s, out = step(s, view(0.74, mode="offboard"), ARM_OFFBOARD)
    assert out.requests == ["arm"]
    s, out = step(s, view(0.76, mode="offboard", armed=True, landed=False), ARM_OFFBOARD)
    assert s.phase == "flying" and out.requests == []
    np.testing.assert_array_equal(out.setpoint, HOVER)


def test_a_rejected_request_is_repeated_only_after_the_retry_interval():
    s, out = step(PolicyState(), view(0.0), ARM_OFFBOARD)
    assert out.requests == ["offboard"]
    s, out = step(s, view(0.1), ARM_OFFBOARD)                # rejected: no longer pending
    assert out.requests == []
    s, out = step(s, view(CFG.command_retry_interval_s + 0.01), ARM_OFFBOARD)
    assert out.requests == ["offboard"]


def test_motors_off_is_idle_thrust_until_landed_then_disarm():
    s = flying_state()
    s, out = step(s, view(1.0, mode="offboard", armed=True, landed=False), MOTORS_OFF)
    assert s.phase == "motors_off" and out.requests == []
    np.testing.assert_array_equal(out.setpoint, np.zeros(4))
    s, out = step(s, view(1.5, mode="offboard", armed=True, landed=True), MOTORS_OFF,
                  control_time=0.0)                            # even with a stale controller
    assert out.requests == ["disarm"] and np.all(out.setpoint == 0)
    s, out = step(s, view(1.6, mode="offboard", armed=False, landed=True), MOTORS_OFF)
    assert s.phase == "idle" and out.requests == []


def test_motors_off_high_above_the_ground_is_a_px4_landing_not_a_drop():
    s = flying_state()
    high = dict(mode="offboard", armed=True, landed=False, height=0.9)
    s, out = step(s, view(1.0, **high), MOTORS_OFF)
    assert s.phase == "landing" and out.requests == ["land"]
    assert out.events and "0.90 m above the ground" in out.events[0]
    np.testing.assert_array_equal(out.setpoint, HOVER)          # no idle thrust in the air
    s, out = step(flying_state(), view(1.0, **{**high, "height": 0.05}), MOTORS_OFF)
    assert s.phase == "motors_off" and np.all(out.setpoint == 0)


def test_motors_off_without_landing_falls_back_to_nav_land():
    s = flying_state()
    s, _ = step(s, view(1.0, mode="offboard", armed=True, landed=False), MOTORS_OFF)
    s, out = step(s, view(1.0 + CFG.motors_off_land_timeout_s + 0.1, mode="offboard", armed=True,
                          landed=False), MOTORS_OFF)
    assert s.phase == "landing" and out.requests == ["land"]


def test_a_land_request_in_flight_is_one_nav_land_and_never_offboard_again():
    land = [1.0, 1.0, 1.0]                  # the supervisor's autopilot_land: arm, offboard held
    s = flying_state()
    s, out = step(s, view(1.0, mode="offboard", armed=True, landed=False), land)
    assert s.phase == "landing" and out.requests == ["land"]
    assert out.events == ["landing requested"]
    s, out = step(s, view(1.02, mode="offboard", armed=True, landed=False, pending={"land"}),
                  land)
    assert out.requests == []               # waiting for the ACK
    requests = []
    for k in range(1, 200):                 # PX4 in LAND (out of OFFBOARD), then on the ground
        t = 1.1 + 0.05 * k
        s, out = step(s, view(t, mode="land", armed=True, landed=t > 8.0), land)
        requests += out.requests
    s, out = step(s, view(12.0, mode="land", armed=False, landed=True), land)
    requests += out.requests
    assert requests == [] and s.phase == "idle"       # PX4 disarmed itself; nothing re-arms
    # Armed and asked to land before OFFBOARD was reached: NAV_LAND, not OFFBOARD.
    s, _ = step(PolicyState(), view(0.0, armed=True, mode="hold", landed=False), [0.0, 1.0, 1.0])
    s, out = step(s, view(0.1, armed=True, mode="hold", landed=False), land)
    assert s.phase == "landing" and out.requests == ["land"]


def test_watchdog_reports_leaving_offboard_and_never_asks_for_it_again():
    s = flying_state()
    s, out = step(s, view(2.0, mode="hold", armed=True, landed=False), ARM_OFFBOARD)
    assert s.phase == "lost" and out.events == ["autopilot left offboard for hold"]
    for t in (2.5, 4.0, 6.0):
        s, out = step(s, view(t, mode="hold", armed=True, landed=False), ARM_OFFBOARD)
        assert out.requests == [] and out.events == []
    s, _ = step(s, view(7.0, mode="hold", armed=True, landed=False), [1.0, 0.0, 0.0])
    s, out = step(s, view(7.1, mode="hold", armed=True, landed=False), ARM_OFFBOARD)
    assert s.phase == "entering" and out.requests == ["offboard"]     # asked for again


def test_low_battery_lands_once_and_refuses_to_arm():
    config = dataclasses.replace(CFG, low_battery_v=14.0)
    s, _ = step(PolicyState(), view(0.0), ARM_OFFBOARD, config=config)
    s, _ = step(s, view(0.02, mode="offboard", armed=True), ARM_OFFBOARD, config=config)
    s, out = step(s, view(5.0, mode="offboard", armed=True, landed=False, battery_v=13.8),
                  ARM_OFFBOARD, config=config)
    assert s.phase == "landing" and out.requests == ["land"] and len(out.events) == 2
    s, out = step(s, view(5.1, mode="land", armed=True, landed=False, battery_v=13.8),
                  ARM_OFFBOARD, config=config)
    assert out.requests == [] and out.events == []
    s, out = step(PolicyState(), view(0.0, battery_v=13.8), ARM_OFFBOARD, config=config)
    assert s.phase == "idle" and out.requests == []
    assert "arming refused: low battery" in out.events


def test_a_vehicle_disarmed_by_px4_is_not_rearmed_by_a_held_request():
    s = flying_state()
    s, out = step(s, view(9.0, mode="land", armed=False, landed=True), ARM_OFFBOARD)
    assert s.phase == "idle"
    for t in (9.5, 11.0, 20.0):
        s, out = step(s, view(t, mode="land"), ARM_OFFBOARD)
        assert out.requests == []


def test_no_setpoint_from_a_stale_or_invalid_controller_or_into_a_dead_link():
    s = flying_state()
    armed = dict(mode="offboard", armed=True, landed=False)
    _, out = step(s, view(3.0, **armed), ARM_OFFBOARD, control_time=3.0 - CFG.setpoint_timeout_s
                  - 0.01)
    assert out.setpoint is None
    _, out = step(s, view(3.0, **armed), ARM_OFFBOARD, control=np.array([np.nan, 0, 0, 0]))
    assert out.setpoint is None
    _, out = step(s, view(3.0, link_ok=False, **armed), MOTORS_OFF)
    assert out.setpoint is None and out.requests == []


def test_telemetry_in_ned_frd_becomes_the_project_state_in_w():
    tel = Telemetry()
    # Level, nose north, at 3 m: PX4 reports identity q_NF; W is ENU, so that is yaw +90 deg.
    tel.attitude.append((1.0, np.array([1.0, 0.0, 0.0, 0.0]), np.array([0.1, 0.2, 0.3])))
    tel.local_position.append((1.0, np.array([1.0, 2.0, -3.0]), np.array([0.5, 0.0, -1.0])))
    tel.imu.append((1.0, np.array([0.0, 0.0, -GRAVITY]), np.array([0.1, 0.2, 0.3])))
    tel.landed_state = 2
    latch = LatchConfig(np.array([10.0, 20.0, 0.1]), 7.0, 0.1, lambda x, y: 0.0)
    out = latch_telemetry(tel, 1.0, False, latch, np.full(38, np.nan))
    np.testing.assert_allclose(out[_FCU][0:3], [12.0, 21.0, 3.1])
    np.testing.assert_allclose(out[_FCU][3:6], [0.0, 0.5, 1.0])
    np.testing.assert_allclose(out[_FCU][6:10], [np.sqrt(0.5), 0, 0, np.sqrt(0.5)], atol=1e-12)
    np.testing.assert_allclose(out[_FCU][10:13], [0.1, -0.2, -0.3])
    np.testing.assert_allclose(out[_IMU], [0, 0, GRAVITY, 0.1, -0.2, -0.3])
    np.testing.assert_array_equal(out[_TRUTH], out[_FCU])        # hardware: no truth
    assert out[_GEAR][0] == 0.0                                   # in the air
    # Lockstep: data stamped after the diagram's time is not used yet.
    early = latch_telemetry(tel, 0.99, True, latch, np.full(38, -7.0))
    assert np.all(early[_FCU] == -7.0) and np.all(early[_IMU] == -7.0)


def test_mavlink_scenarios_load_and_never_build_outside_vioquad_fly():
    from vioquad_drake.config.loader import ScenarioError
    from vioquad_drake.config.scenario import load_scenario
    from vioquad_drake.core.paths import DIAGRAMS_DIR
    from vioquad_drake.stack.build import build_diagram
    for name in ("hardware_hover", "hardware_landing", "sitl_landing"):
        scenario = load_scenario(DIAGRAMS_DIR / f"{name}.yaml")
        assert scenario.vehicle.kind == "mavlink"
    landing = load_scenario(DIAGRAMS_DIR / "hardware_landing.yaml")
    assert (landing.estimator.kind, landing.controller.kind, landing.mission.kind) == (
        "vio", "pampc", "search_and_land")
    with pytest.raises(ScenarioError, match="only under `vioquad fly`"):
        build_diagram(hover_scenario())       # e.g. `vioquad sim` on a hardware scenario


def fly_hover(tmp_path, *overrides):
    """hardware_hover.yaml against tools/fake_px4.py in its own process; the peer's ground
    truth (HIL_STATE_QUATERNION, `sitl`) is logged to judge the flight, nothing else changes."""
    from vioquad_drake.stack.fly import fly
    scenario = hover_scenario("vehicle.mavlink.sitl=true", *overrides)
    summary, report = fly(scenario, tmp_path, spawn_peer=True, progress=False)
    log = np.load(tmp_path / "log.npz")
    modes = dict((name, t) for t, name in reversed(summary["modes"]))
    t, z = log["true_state_t"], log["true_state"][:, 2]
    hover = (t >= modes["hover"]) & (t <= modes["landing"])
    return summary, report, modes, z[hover], (tmp_path / "peer.log").read_text()


def check_landed_and_disarmed(summary, peer_log, max_speed=0.5, commanded=True):
    assert summary["landed"] and summary["modes"][-1][1] == "landed"
    assert summary["touchdown_speed_mps"] <= max_speed
    events = [line.split("] ", 1)[1] for line in peer_log.splitlines() if "] " in line]
    disarms = [e for e in events if e.startswith("disarmed")]
    assert disarms and events.index(disarms[-1]) > events.index("landed")
    if commanded:                                            # motors off = disarm once landed
        assert disarms[-1] == "disarmed (commanded)"


@pytest.mark.slow
@pytest.mark.timeout(300)      # lockstep: as slow as the machine
def test_hardware_hover_in_lockstep_holds_one_metre_lands_and_disarms(tmp_path):
    summary, report, modes, z, peer_log = fly_hover(tmp_path, "vehicle.mavlink.lockstep=true")
    assert modes["landing"] - modes["hover"] == pytest.approx(5.0, abs=0.05)
    assert len(z) > 450                                       # 5 s of the 100 Hz log
    assert np.all(np.abs(z - 1.0) <= 0.1), (z.min(), z.max())
    check_landed_and_disarmed(summary, peer_log)
    assert "running free" not in peer_log


@pytest.mark.slow
@pytest.mark.realtime
@pytest.mark.timeout(150)
def test_hardware_hover_in_real_time_against_the_peer(tmp_path):
    summary, report, modes, z, peer_log = fly_hover(tmp_path)
    # With latency the mission may call touchdown early (see the report): then the interface
    # has PX4 land it (at MPC_LAND_SPEED 0.7 m/s) rather than idling it out of the air.
    check_landed_and_disarmed(summary, peer_log, max_speed=0.8, commanded=False)
    assert report["setpoint_rate_hz"] >= 20.0
    assert report["latency_ms"] is not None and report["timesync_samples"] > 10
    assert report["link_lost_at"] is None
    if report["lag_max_s"] > hover_scenario().vehicle.mavlink.setpoint_timeout_s:
        pytest.skip(f"this machine did not keep the diagram in real time (lag up to "
                    f"{report['lag_max_s']:.2f} s): the real-time hold is not judged")
    assert np.all(np.abs(z - 1.0) <= 0.1), (z.min(), z.max())
