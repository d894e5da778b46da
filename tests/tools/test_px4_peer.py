"""The interface's link against tools/fake_px4.py over loopback UDP: mode and arming sequences
with their ACKs, retries, the offboard rules, failsafes, link loss and garbage on the wire."""

import socket
import time

import numpy as np
import pytest

from vioquad_drake.core.port_types import GRAVITY
from vioquad_drake.hardware.mavlink_link import local_port, mavlink
from vioquad_drake.hardware.mavlink_vehicle import LatchConfig
from vioquad_drake.hardware.px4_modes import MAIN_OFFBOARD
from vioquad_drake.hardware.thrust_map import ThrustMap

from tests.px4_peer_harness import (vehicle_on_link, Px4Params, arm, hover_scenario, link_and_peer, set_mode,
                                    stream_setpoints, wait_command, wait_for)

R = mavlink
pytestmark = pytest.mark.realtime      # the peer and the link in real time


@pytest.mark.timeout(30)
def test_offboard_needs_a_second_of_setpoints_then_arming_is_acked():
    with link_and_peer() as (link, peer):
        refused = wait_command(set_mode(link, MAIN_OFFBOARD))
        assert refused.state == "rejected"
        assert refused.result == R.MAV_RESULT_TEMPORARILY_REJECTED
        stream_setpoints(link, 0.6)
        early = wait_command(set_mode(link, MAIN_OFFBOARD))
        assert early.state == "rejected", "PX4 wants more than 1 s of setpoints"
        stream_setpoints(link, 0.6)
        accepted = wait_command(set_mode(link, MAIN_OFFBOARD))
        assert accepted.state == "accepted" and accepted.sends == 1
        armed = wait_command(arm(link))
        assert armed.state == "accepted" and peer.commander.armed
        # The next heartbeats carry PX4's mode and the armed flag.
        assert wait_for(lambda: link.telemetry.heartbeat_time > armed.t_done, 2.0)
        assert link.telemetry.armed and link.telemetry.mode == "offboard"
        disarmed = wait_command(arm(link, 0.0))
        assert disarmed.state == "accepted" and not peer.commander.armed
        # TIMESYNC: the estimated offset is the peer's clock minus ours, to a millisecond.
        assert len(link.timesync) >= 5 and link.latency_s() < 0.005
        true_offset = peer.clock() - link.now()
        assert link.clock_offset == pytest.approx(true_offset, abs=2e-3)


@pytest.mark.timeout(30)
def test_a_lost_command_is_resent_with_the_next_confirmation():
    scenario = hover_scenario("vehicle.mavlink.command_timeout_s=0.2")
    with link_and_peer(scenario, peer_kwargs={"drop_commands": 1}) as (link, peer):
        handle = wait_command(link.command(R.MAV_CMD_SET_MESSAGE_INTERVAL,
                                           (R.MAVLINK_MSG_ID_HIGHRES_IMU, 5000.0)))
        assert handle.state == "accepted" and handle.sends == 2
        seen = [(c[1], c[2], c[3]) for c in peer.commands]
        assert seen == [(R.MAV_CMD_SET_MESSAGE_INTERVAL, 0, None),
                        (R.MAV_CMD_SET_MESSAGE_INTERVAL, 1, R.MAV_RESULT_ACCEPTED)]


@pytest.mark.timeout(30)
def test_an_unanswered_command_gives_up_after_its_retries():
    scenario = hover_scenario("vehicle.mavlink.command_timeout_s=0.1",
                              "vehicle.mavlink.command_retries=2")
    with link_and_peer(scenario, peer_kwargs={"drop_commands": 100}) as (link, peer):
        handle = wait_command(link.command(R.MAV_CMD_NAV_LAND, name="land"))
        assert handle.state == "no_ack" and handle.sends == 3
        assert [c[2] for c in peer.commands] == [0, 1, 2]
        assert peer.commander.mode != "land"


@pytest.mark.timeout(40)
def test_in_air_disarm_is_refused_and_lost_setpoints_mean_hold_then_land():
    scenario = hover_scenario()
    thrust = ThrustMap(scenario.vehicle.mavlink.thrust_map).thrust
    params = Px4Params(COM_FAIL_ACT_T=0.5, COM_DISARM_LAND=0.5)
    with link_and_peer(scenario, peer_kwargs={"params": params}) as (link, peer):
        stream_setpoints(link, 1.2)
        assert wait_command(set_mode(link, MAIN_OFFBOARD)).state == "accepted"
        assert wait_command(arm(link)).state == "accepted"
        stream_setpoints(link, 0.8, thrust=thrust(GRAVITY + 2.0))      # climb, level
        height = peer.true_state()[2] - peer.params.rest_height
        assert height > 0.2
        refused = wait_command(arm(link, 0.0))
        assert refused.state == "rejected" and refused.result == R.MAV_RESULT_DENIED
        assert peer.commander.armed
        stream_setpoints(link, 0.3, thrust=thrust(GRAVITY))
        last_setpoint = peer.commander.last_setpoint          # the interface goes quiet
        assert wait_for(lambda: not peer.commander.armed, 15.0), peer.commander.log
        log = peer.commander.log
        times = {text: t for t, text in log}
        t_hold = times["mode hold (failsafe: offboard lost)"]
        t_land = times["mode land (failsafe action)"]
        # COM_OF_LOSS_T on the peer's 5 ms ticks (times are sums of ticks: allow rounding)
        assert 1.0 - 1e-9 <= t_hold - last_setpoint <= 1.0 + 0.02 + 1e-9
        assert t_land - t_hold == pytest.approx(0.5, abs=0.011)    # COM_FAIL_ACT_T
        assert times["landed"] > t_land
        assert "disarmed (auto-disarm after landing)" in times
        assert peer.true_state()[2] - peer.params.rest_height < 0.01


@pytest.mark.timeout(40)
def test_peer_gone_is_link_loss_within_the_timeout_and_setpoints_stop():
    scenario = hover_scenario()
    with link_and_peer(scenario) as (link, peer):
        latch = LatchConfig(np.zeros(3), 7.0, 0.1, lambda x, y: 0.0)
        simulator, vehicle = vehicle_on_link(scenario, link, latch, (0.0, 1.0, 0.0))  # never arm
        simulator.Initialize()
        simulator.AdvanceTo(1.0)
        sent = np.array(link.setpoint_times)
        assert (len(sent) - 1) / (sent[-1] - sent[0]) >= 20.0
        assert peer.setpoints_in > 0
        # The diagram stalls for 0.6 s: when it catches up, the control it computes for the
        # missed instants is older than setpoint_timeout_s and never goes out.
        paused = link.wall()
        time.sleep(0.6)
        simulator.AdvanceTo(2.0)
        sent, ages = np.array(link.setpoint_times), np.array(link.setpoint_ages)
        after = sent > paused
        timeout = scenario.vehicle.mavlink.setpoint_timeout_s
        assert sent[after][0] - paused > 0.6 - timeout
        assert np.max(ages) <= timeout and np.max(ages[~after]) < 0.05
        assert after.sum() < 50 * (1.0 - 0.6 + timeout)      # the stale part was never sent
        t_stop = link.now()
        peer.stop()
        simulator.AdvanceTo(2.0 + scenario.vehicle.mavlink.link_timeout_s + 1.0)
        status = vehicle.GetOutputPort("vehicle_status").Eval(
            vehicle.GetMyContextFromRoot(simulator.get_context()))
        assert not status.link_ok
        detection = link.link_lost_time - t_stop
        assert 0.0 < detection <= scenario.vehicle.mavlink.link_timeout_s + 0.25
        assert link.setpoint_times[-1] <= link.link_lost_time + 0.05


@pytest.mark.timeout(30)
def test_garbage_datagrams_are_ignored_by_both_ends():
    with link_and_peer() as (link, peer):
        rng = np.random.default_rng(9)
        good = link.conn.mav.heartbeat_encode(6, 8, 0, 0, 4).pack(link.conn.mav)
        bad_crc = good[:-1] + bytes([good[-1] ^ 0xFF])
        junk = [rng.bytes(int(n)) for n in rng.integers(1, 300, 300)]
        junk += [b"\xfd" + rng.bytes(40), bad_crc, good[:7], b"\xfe\x09" + rng.bytes(20)]
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for target in (local_port(link.conn), local_port(peer.conn)):
            for datagram in junk:
                sock.sendto(datagram, ("127.0.0.1", target))
        sock.close()
        time.sleep(0.3)
        handle = wait_command(link.command(R.MAV_CMD_SET_MESSAGE_INTERVAL,
                                           (R.MAVLINK_MSG_ID_SYS_STATUS, 1e6)))
        assert handle.state == "accepted"
        assert link._thread.is_alive() and peer._thread.is_alive()
        assert link.link_ok and link.now() - link.telemetry.heartbeat_time < 1.5
        with link.lock:
            assert link.telemetry.imu and link.telemetry.imu[-1][0] > link.now() - 0.2


@pytest.mark.timeout(30)
def test_state_estimate_goes_to_px4_as_vio_odometry_at_30_hz():
    """Known case: 1 m east, 2 m north, 3 m up, nose north, moving north at 1 m/s, yawing left
    at 0.2 rad/s -> LOCAL_FRD (2, 1, -3), level identity attitude, BODY_FRD velocity (1, 0, 0),
    yaw rate -0.2 (FRD)."""
    scenario = hover_scenario()
    with link_and_peer(scenario) as (link, peer):
        x = np.zeros(13)
        x[0:3], x[3:6] = [1.0, 2.0, 3.0], [0.0, 1.0, 0.0]
        x[6:10], x[12] = [np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)], 0.2
        latch = LatchConfig(np.zeros(3), 7.0, 0.1, lambda x, y: 0.0)
        simulator, vehicle = vehicle_on_link(scenario, link, latch, state_estimate=x)
        simulator.Initialize()
        simulator.AdvanceTo(1.0)
        time.sleep(0.1)
        received = list(peer.odometry_in)
        assert 27 <= len(received) <= 33                      # 30 Hz for 1 s
        m = received[-1][1]
        assert (m.frame_id, m.child_frame_id) == (R.MAV_FRAME_LOCAL_FRD, R.MAV_FRAME_BODY_FRD)
        assert m.estimator_type == R.MAV_ESTIMATOR_TYPE_VIO
        np.testing.assert_allclose([m.x, m.y, m.z], [2.0, 1.0, -3.0], atol=1e-6)
        np.testing.assert_allclose(m.q, [1.0, 0.0, 0.0, 0.0], atol=1e-6)
        np.testing.assert_allclose([m.vx, m.vy, m.vz], [1.0, 0.0, 0.0], atol=1e-6)
        np.testing.assert_allclose([m.rollspeed, m.pitchspeed, m.yawspeed], [0, 0, -0.2],
                                   atol=1e-6)
        stamps = np.array([r[1].time_usec for r in received]) * 1e-6
        assert np.all(np.diff(stamps) > 0)                    # our clock, for PX4's timesync


@pytest.mark.timeout(30)
def test_low_battery_from_sys_status_blocks_arming():
    scenario = hover_scenario("vehicle.mavlink.low_battery_v=14.5")
    with link_and_peer(scenario, peer_kwargs={"battery_v": 14.0}) as (link, peer):
        latch = LatchConfig(np.zeros(3), 7.0, 0.1, lambda x, y: 0.0)
        simulator, vehicle = vehicle_on_link(scenario, link, latch, (1.0, 1.0, 0.0))
        assert wait_for(lambda: np.isfinite(link.telemetry.battery_v), 2.0)
        simulator.Initialize()
        simulator.AdvanceTo(1.5)
        status = vehicle.GetOutputPort("vehicle_status").Eval(
            vehicle.GetMyContextFromRoot(simulator.get_context()))
        assert status.battery_v == pytest.approx(14.0, abs=1e-3)
        assert "arming refused: low battery" in [text for _, text in vehicle.events]
        assert not peer.commander.armed
        assert R.MAV_CMD_COMPONENT_ARM_DISARM not in [c[1] for c in peer.commands]


@pytest.mark.timeout(60)
def test_external_vision_arrives_as_ekf2_reads_it():
    """Our ODOMETRY through PX4's receiver rules: position variances in the local frame (the
    diagonal), the body-axis velocity covariance rotated back into the local frame, quality
    against EKF2_EV_QMIN, a reset_counter change noticed."""
    from vioquad_drake.core.port_types import VioStatus
    from vioquad_drake.core.rotations import yaw_to_quat
    from vioquad_drake.hardware.mavlink_vehicle import odometry_extras
    state = np.concatenate([[1.0, 2.0, 3.0], [0.0, 2.0, 0.0], yaw_to_quat(np.pi / 2),
                            [0.0, 0.0, 0.0]])                 # flying north, facing north
    pose = np.diag([0.0, 0.0, 25e-4, 1e-4, 4e-4, 9e-4])        # yaw std 0.05; x/y/z in body
    vel_W = np.diag([9e-4, 1e-4, 4e-4])                        # east, north, up
    with link_and_peer() as (link, peer):
        for resets in (0, 1):
            status = VioStatus(initialised=True, healthy=True, resets=resets,
                               pose_covariance=pose, velocity_covariance=vel_W)
            link.send_odometry(1.0, state, **odometry_extras(state, status))
            assert wait_for(lambda: len(peer.ev_in) > resets, 5.0)
        ev = peer.ev_in[0]
        # body forward = north (x), left = west (y), up = -down (z)
        np.testing.assert_allclose(ev["position_variance"], [1e-4, 4e-4, 9e-4], rtol=1e-5)
        np.testing.assert_allclose(ev["orientation_variance"], [0.0, 0.0, 25e-4], atol=1e-9)
        # local NED: north var 1e-4 plus the yaw's share across the 2 m/s... which is east
        np.testing.assert_allclose(ev["velocity_variance"],
                                   [1e-4, 9e-4 + (2.0 * 0.05) ** 2, 4e-4], rtol=1e-4)
        np.testing.assert_allclose(ev["velocity"], [2.0, 0.0, 0.0], atol=1e-5)
        assert ev["fused"] and 1 <= ev["quality"] <= 100
        assert peer.ev_in[1]["reset_counter"] == 1
        link.send_odometry(1.1, state, **odometry_extras(state, VioStatus(initialised=False)))
        assert wait_for(lambda: len(peer.ev_in) > 2, 5.0)
        assert peer.ev_in[2]["quality"] == -1 and not peer.ev_in[2]["fused"]
