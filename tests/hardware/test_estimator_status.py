"""PX4's own estimate on the MAVLink path: ESTIMATOR_STATUS's flags decide whether PX4 could LAND
on it (`estimate_healthy`), the link parses the message into its telemetry, MavlinkVehicle's
`vehicle_status.estimate_ok` holds while the newest one is healthy and fresh, and against the
PX4-semantics peer it follows the peer's estimate."""

import pytest

from vioquad_drake.core.port_types import VehicleStatus
from vioquad_drake.hardware.mavlink_link import MavlinkLink, mavlink
from vioquad_drake.hardware.px4_telemetry import (ESTIMATE_LAND_FLAGS, LinkTelemetry,
                                                   estimate_healthy)
from vioquad_drake.hardware.mavlink_vehicle import (ESTIMATOR_STATUS_MAX_AGE_S, LatchConfig,
                                                    latch_estimate_ok)

from tests.px4_peer_harness import LOOPBACK_ANY_PORT, hover_scenario, link_and_peer, wait_for, vehicle_on_link

R = mavlink
GOOD = (R.ESTIMATOR_ATTITUDE | R.ESTIMATOR_VELOCITY_HORIZ | R.ESTIMATOR_VELOCITY_VERT
        | R.ESTIMATOR_POS_HORIZ_REL | R.ESTIMATOR_POS_VERT_ABS | R.ESTIMATOR_PRED_POS_HORIZ_REL)


def test_healthy_for_land_needs_a_local_position_aided_now_and_no_fault():
    assert ESTIMATE_LAND_FLAGS == GOOD
    assert estimate_healthy(GOOD)
    assert estimate_healthy(GOOD | R.ESTIMATOR_POS_HORIZ_ABS | R.ESTIMATOR_POS_VERT_AGL)
    for missing in (R.ESTIMATOR_ATTITUDE, R.ESTIMATOR_VELOCITY_HORIZ, R.ESTIMATOR_VELOCITY_VERT,
                    R.ESTIMATOR_POS_HORIZ_REL, R.ESTIMATOR_POS_VERT_ABS,
                    R.ESTIMATOR_PRED_POS_HORIZ_REL):   # the last: dead reckoning, no aiding
        assert not estimate_healthy(GOOD & ~missing), missing
    assert not estimate_healthy(GOOD | R.ESTIMATOR_GPS_GLITCH)
    assert not estimate_healthy(GOOD | R.ESTIMATOR_ACCEL_ERROR)
    assert not estimate_healthy(0)


def test_the_link_parses_estimator_status_into_its_telemetry():
    scenario = hover_scenario()
    link = MavlinkLink(scenario.vehicle.mavlink, url=LOOPBACK_ANY_PORT)   # not started
    try:
        px4 = R.MAVLink(None, srcSystem=link.target_system, srcComponent=1)
        for flags in (GOOD, GOOD | R.ESTIMATOR_GPS_GLITCH):
            msg = R.MAVLink_estimator_status_message(2_500_000, flags, 0.1, 0.2, 0.3, 0.0, 0.0,
                                                     0.0, 0.05, 0.08)
            link._handle(px4.decode(bytearray(msg.pack(px4))))
        (t0, flags0, ok0, _), (_, flags1, ok1, _) = link.telemetry.estimator
        assert flags0 == GOOD and ok0 and flags1 & R.ESTIMATOR_GPS_GLITCH and not ok1
        assert t0 > 0.0                   # on our clock (no TIMESYNC yet: the arrival)
    finally:
        link.close()


def test_estimate_ok_only_while_the_newest_status_is_healthy_and_fresh():
    tel = LinkTelemetry()
    assert not latch_estimate_ok(tel, 5.0, False)                 # never received
    tel.estimator.append((4.0, GOOD, True, 4.01))               # (stamp, flags, ok, arrival)
    assert latch_estimate_ok(tel, 5.0, False)
    assert not latch_estimate_ok(tel, 4.01 + ESTIMATOR_STATUS_MAX_AGE_S + 0.01, False)
    tel.estimator.append((5.0, GOOD & ~R.ESTIMATOR_POS_HORIZ_REL, False, 5.0))
    assert not latch_estimate_ok(tel, 5.1, False)
    assert latch_estimate_ok(tel, 4.5, True)      # lockstep: the newest not after the diagram's
    assert VehicleStatus().estimate_ok is False                  # SimVehicle: no autopilot


@pytest.mark.realtime
@pytest.mark.timeout(40)
def test_vehicle_status_follows_the_peers_estimator_status():
    scenario = hover_scenario()
    with link_and_peer(scenario) as (link, peer):
        latch = LatchConfig(peer.spawn.copy(), 7.0, peer.params.rest_height, lambda x, y: 0.0)
        simulator, vehicle = vehicle_on_link(scenario, link, latch)        # never armed
        simulator.Initialize()
        context = vehicle.GetMyContextFromRoot(simulator.get_context())

        def estimate_ok_within(seconds):
            """Fly the diagram up to `seconds` more; the status' estimate_ok at each 50 ms."""
            seen = []
            end = simulator.get_context().get_time() + seconds
            while simulator.get_context().get_time() < end - 1e-9:
                simulator.AdvanceTo(simulator.get_context().get_time() + 0.05)
                seen.append(vehicle.GetOutputPort("vehicle_status").Eval(context).estimate_ok)
            return seen

        # The peer's 1 Hz ESTIMATOR_STATUS: healthy within its first period, then held.
        seen = estimate_ok_within(2.5)
        assert True in seen
        first = seen.index(True)
        # not stale between two messages (a loaded machine may stall the peer's thread)
        assert sum(seen[first:]) >= 0.9 * len(seen[first:])
        peer.estimate_healthy = False             # its horizontal aiding gone
        seen = estimate_ok_within(2.0)
        assert seen[-1] is False and not any(seen[seen.index(False):])
        assert wait_for(lambda: not link.telemetry.estimator[-1][2], 1.0)
        flags = link.telemetry.estimator[-1][1]
        assert flags & R.ESTIMATOR_ATTITUDE and not flags & R.ESTIMATOR_POS_HORIZ_REL
        peer.estimate_healthy = True              # healthy again, then nothing comes: stale
        assert True in estimate_ok_within(1.5)
        peer.stop()
        seen = estimate_ok_within(ESTIMATOR_STATUS_MAX_AGE_S + 0.3)
        assert seen[-1] is False
