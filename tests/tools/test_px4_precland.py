"""PX4's precision landing in the peer, as PX4's documentation and navigator (precland.cpp)
have it: approach at altitude, descend within PLD_HACC_RAD (both axes) after 2 s; a target lost
(PLD_BTOUT) high up starts again where the vehicle is, and without a target for 2 s the
required mode searches at PLD_SRCH_ALT above home (PLD_SRCH_TOUT, then a normal landing); at
most 1 + PLD_MAX_SRCH starts; lost near the target, the final approach; opportunistic without a
target, a normal landing at once. The closed loop: the peer's vehicle lands on a
LANDING_TARGET."""

import numpy as np
import pytest

from vioquad_drake._data.tools.px4_precland import (APPROACH_SETTLE_S, APPROACH_TIMEOUT_S,
                                                    SEARCH_SETTLE_S, START_POINT_WAIT_S,
                                                    PrecLand, PrecLandParams)

P = PrecLandParams()
TARGET = np.array([1.0, 0.5, 0.0])
DT = 0.05


def run(pl, t0, t1, position, target_until=np.inf, target_from=-np.inf):
    """Steps over [t0, t1) at a still `position`, LANDING_TARGET in [target_from,
    target_until]; returns the last output and the time after it."""
    t, out = t0, None
    while t < t1 - 1e-9:
        if target_from <= t <= target_until:
            pl.on_target(t, TARGET)
        out = pl.step(t, position)
        t += DT
    return out, t


def descending(t_end=3.0):
    """A landing in its descent at 3 m above TARGET at t_end."""
    pl = PrecLand(P, land_speed=0.7, home_z=0.0)
    run(pl, 0.0, t_end, [*TARGET[0:2], 3.0])
    assert pl.state == "descend_above_target"
    return pl


def test_approach_at_altitude_then_descend_above_the_target():
    pl = PrecLand(P, land_speed=0.7, home_z=0.0)
    (sp, speed), _ = run(pl, 0.0, 0.5, [0.0, 0.0, 3.0])
    assert pl.state == "horizontal_approach" and speed == 0.0
    np.testing.assert_allclose(sp, [1.0, 0.5, 3.0])              # over the target, same altitude
    # Within PLD_HACC_RAD on each axis (not of the distance): it descends after the settle time.
    above = [1.0 + 0.9 * P.PLD_HACC_RAD, 0.5 + 0.9 * P.PLD_HACC_RAD, 3.0]
    run(pl, 0.5, 0.5 + APPROACH_SETTLE_S - 0.1, above)
    assert pl.state == "horizontal_approach"
    (sp, speed), _ = run(pl, 0.5 + APPROACH_SETTLE_S - 0.1, 0.5 + APPROACH_SETTLE_S + 0.2, above)
    assert pl.state == "descend_above_target" and speed == 0.7
    np.testing.assert_allclose(sp[0:2], TARGET[0:2])


def test_the_approach_flies_to_where_the_target_was_last_seen():
    """Unseen on the way there it is not lost; seen nowhere once there, it is."""
    pl = PrecLand(P, land_speed=0.7, home_z=0.0)
    run(pl, 0.0, 0.2, [-2.0, 0.0, 3.0])
    (sp, _), t = run(pl, 0.2, 0.2 + P.PLD_BTOUT + 1.0, [-2.0, 0.0, 3.0], target_until=0.2)
    assert pl.state == "horizontal_approach"
    np.testing.assert_allclose(sp, [1.0, 0.5, 3.0])
    run(pl, t, t + 0.1, [1.0, 0.5, 3.0], target_until=0.2)
    assert pl.state == "start" and pl.starts == 2


def test_the_approach_times_out_into_a_normal_landing():
    pl = PrecLand(P, land_speed=0.7, home_z=0.0)
    (sp, speed), _ = run(pl, 0.0, APPROACH_TIMEOUT_S + 0.2, [-2.0, 0.0, 3.0])  # never there
    assert pl.state == "fallback" and speed == 0.7
    np.testing.assert_allclose(sp[0:2], [-2.0, 0.0])             # lands where it is


def test_a_target_lost_high_up_starts_again_then_searches_at_the_search_altitude():
    pl = descending()
    here = [*TARGET[0:2], 2.0]
    # The target stays valid for PLD_BTOUT after its last message: the descent goes on.
    run(pl, 3.0, 3.0 + P.PLD_BTOUT - 0.1, here, target_until=3.0)
    assert pl.state == "descend_above_target"
    (sp, speed), t = run(pl, 3.0 + P.PLD_BTOUT - 0.1, 3.0 + P.PLD_BTOUT + 0.2, here,
                         target_until=3.0)
    assert pl.state == "start" and pl.starts == 2 and speed == 0.0
    np.testing.assert_allclose(sp, here)                         # holds where it lost it
    (sp, _), t = run(pl, t, t + START_POINT_WAIT_S + 0.2, here, target_until=3.0)
    assert pl.state == "search" and sp[2] == P.PLD_SRCH_ALT
    np.testing.assert_allclose(sp[0:2], TARGET[0:2])
    # Seen again 4 m up: it stops climbing within 1 m, settles, then approaches.
    t_seen = t + 1.0
    (sp, _), t = run(pl, t, t_seen + 0.1, [*TARGET[0:2], 4.0], target_from=t_seen)
    assert pl.state == "search" and sp[2] == pytest.approx(5.0)
    run(pl, t, t_seen + SEARCH_SETTLE_S + 0.2, [*TARGET[0:2], 4.0], target_from=t_seen)
    assert pl.state == "horizontal_approach"


def test_a_search_that_finds_nothing_times_out_into_a_normal_landing():
    pl = PrecLand(P, land_speed=0.7, home_z=0.0)
    (sp, speed), t = run(pl, 0.0, START_POINT_WAIT_S + 0.2, [2.0, 2.0, 3.0],
                         target_until=-1.0)                      # required, no target at all
    assert pl.state == "search" and speed == 0.0 and sp[2] == P.PLD_SRCH_ALT
    t_search = pl.since
    run(pl, t, t_search + P.PLD_SRCH_TOUT - 0.1, [2.0, 2.0, 10.0], target_until=-1.0)
    assert pl.state == "search"
    (sp, speed), _ = run(pl, t_search + P.PLD_SRCH_TOUT - 0.1, t_search + P.PLD_SRCH_TOUT + 0.2,
                         [2.0, 2.0, 10.0], target_until=-1.0)
    assert pl.state == "fallback" and "search timed out" in pl.log[-1][1]
    assert speed == 0.7 and np.allclose(sp[0:2], [2.0, 2.0])     # lands where it is


def test_at_most_max_searches_starts_again_after_losses_then_lands_normally():
    pl = descending()
    t = 3.0
    for k in range(P.PLD_MAX_SRCH):
        # Lost (PLD_BTOUT), then seen again at once from the start point: an approach.
        _, t = run(pl, t, t + P.PLD_BTOUT + 0.2, [*TARGET[0:2], 3.0], target_until=t)
        assert pl.state == "start" and pl.starts == k + 2
        _, t = run(pl, t, t + 0.1, [*TARGET[0:2], 3.0])
        assert pl.state == "horizontal_approach"
    _, t = run(pl, t, t + P.PLD_BTOUT + 0.2, [*TARGET[0:2], 3.0], target_until=t)
    assert pl.state == "fallback" and "starts used up" in pl.log[-1][1]


def test_a_target_lost_near_it_is_the_final_approach_on_the_last_target():
    pl = descending()
    low = [1.02, 0.5, TARGET[2] + 0.5 * P.PLD_FAPPR_ALT]
    run(pl, 3.0, 3.4, low, target_until=3.0)
    assert pl.state == "descend_above_target"                    # within 0.5 s: not yet
    (sp, speed), _ = run(pl, 3.4, 3.7, low, target_until=3.0)
    assert pl.state == "final_approach" and speed == 0.7
    np.testing.assert_allclose(sp[0:2], TARGET[0:2])              # the last target's place


def test_opportunistic_without_a_target_lands_normally_at_once():
    pl = PrecLand(P, land_speed=0.7, home_z=0.0, required=False)
    sp, speed = pl.step(0.0, [2.0, 2.0, 3.0])
    assert pl.state == "fallback" and speed == 0.7 and pl.starts == 1


def test_landed_is_done():
    pl = descending()
    sp, speed = pl.step(3.0, [*TARGET[0:2], 0.1], landed=True)
    assert pl.state == "done" and speed == 0.0


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_the_peers_vehicle_lands_on_the_landing_target():
    """The peer's SimVehicle, spawned at 2 m, in PRECLAND with a target 1.0 m east, 0.5 m
    north: it ends on the ground within PLD_HACC_RAD of the target."""
    from vioquad_drake._data.tools.fake_px4 import FakePx4
    from vioquad_drake.hardware.px4_modes import MAIN_AUTO, SUB_AUTO_PRECLAND, encode
    from tests.px4_peer_harness import hover_scenario
    peer = FakePx4(hover_scenario("vehicle.initial_position=[0.0, 0.0, 2.0]"),
                   url="udpout:127.0.0.1:9")
    try:
        c = peer.commander
        c.armed, c.landed, c.ever_airborne = True, False, True
        c._set_mode(0.0, encode(MAIN_AUTO, SUB_AUTO_PRECLAND))
        target_W = peer.spawn * [1, 1, 0] + [1.0, 0.5, 0.0]
        while peer.t < 40.0 and not c.landed:
            c.on_landing_target(peer.t, target_W)
            state = peer.true_state()
            control, command = c.step(peer.t, state, 0.0, peer.tick)
            peer.control_port.FixValue(peer.context, control)
            peer.command_port.FixValue(peer.context, command)
            peer.simulator.AdvanceTo(peer.t + peer.tick)
            peer.t = peer.context.get_time()
        state = peer.true_state()
        assert c.landed, [x for x in c.log]
        error = np.linalg.norm(state[0:2] - target_W[0:2])
        assert error <= PrecLandParams().PLD_HACC_RAD, error
        assert any("descend_above_target" in text for _, text in c.log)
    finally:
        peer.conn.close()
