"""PX4's precision landing in the peer, as PX4 documents it: approach at altitude, descend
within PLD_HACC_RAD, a target lost high up starts a search at PLD_SRCH_ALT (at most
PLD_MAX_SRCH, each PLD_SRCH_TOUT long) and then a normal landing; lost near the ground, the
final approach; opportunistic without a target, a normal landing at once. The closed loop: the
peer's vehicle lands on a LANDING_TARGET."""

import numpy as np
import pytest

from vioquad_drake._data.tools.px4_precland import APPROACH_SETTLE_S, PrecLand, PrecLandParams

P = PrecLandParams()
TARGET = np.array([1.0, 0.5, 0.0])


def run(pl, t0, t1, position, height, target_until=np.inf, dt=0.05):
    t, out = t0, None
    while t < t1 - 1e-9:
        if t <= target_until:
            pl.on_target(t, TARGET)
        out = pl.step(t, position, height)
        t += dt
    return out


def test_approach_at_altitude_then_descend_above_the_target():
    pl = PrecLand(P, land_speed=0.7, home_z=0.0)
    sp, speed = run(pl, 0.0, 0.5, [0.0, 0.0, 3.0], 3.0)
    assert pl.state == "horizontal_approach" and speed == 0.0
    np.testing.assert_allclose(sp, [1.0, 0.5, 3.0])              # over the target, same altitude
    # Above the target (within PLD_HACC_RAD): it descends after the settle time, not before.
    above = [1.0 + 0.5 * P.PLD_HACC_RAD, 0.5, 3.0]
    run(pl, 0.5, 0.5 + APPROACH_SETTLE_S - 0.1, above, 3.0)
    assert pl.state == "horizontal_approach"
    sp, speed = run(pl, 0.5 + APPROACH_SETTLE_S - 0.1, 0.5 + APPROACH_SETTLE_S + 0.2, above, 3.0)
    assert pl.state == "descend_above_target" and speed == 0.7
    np.testing.assert_allclose(sp[0:2], TARGET[0:2])


def test_a_target_lost_high_up_searches_at_most_max_times_then_lands_normally():
    pl = PrecLand(P, land_speed=0.7, home_z=0.0)
    run(pl, 0.0, 3.0, [1.0, 0.5, 3.0], 3.0)
    assert pl.state == "descend_above_target"
    t = 3.0
    for k in range(1, P.PLD_MAX_SRCH + 1):
        # No LANDING_TARGET for PLD_BTOUT: a search at PLD_SRCH_ALT above home.
        sp, _ = run(pl, t, t + P.PLD_BTOUT + 0.2, [1.0, 0.5, 2.0], 2.0, target_until=t)
        assert pl.state == "search" and pl.searches == k and sp[2] == P.PLD_SRCH_ALT
        t += P.PLD_BTOUT + 0.2
        run(pl, t, t + 0.2, [1.0, 0.5, 5.0], 5.0)               # found again: approach
        assert pl.state == "horizontal_approach"
        t += 0.2
    run(pl, t, t + P.PLD_BTOUT + 0.2, [1.0, 0.5, 5.0], 5.0, target_until=t)
    assert pl.state == "fallback" and pl.searches == P.PLD_MAX_SRCH
    sp, speed = pl.step(t + 6.0, [3.0, 3.0, 8.0], 8.0)
    assert speed == 0.7 and np.allclose(sp[0:2], [1.0, 0.5])    # lands where it was


def test_a_search_that_finds_nothing_times_out_into_a_normal_landing():
    pl = PrecLand(P, land_speed=0.7, home_z=0.0)
    sp, speed = pl.step(0.0, [2.0, 2.0, 3.0], 3.0)              # required, no target yet
    assert pl.state == "search" and speed == 0.0 and sp[2] == P.PLD_SRCH_ALT
    run(pl, 0.0, P.PLD_SRCH_TOUT - 0.1, [2.0, 2.0, 10.0], 10.0, target_until=-1.0)
    assert pl.state == "search"
    run(pl, P.PLD_SRCH_TOUT - 0.1, P.PLD_SRCH_TOUT + 0.2, [2.0, 2.0, 10.0], 10.0,
        target_until=-1.0)
    assert pl.state == "fallback" and "search timed out" in pl.log[-1][1]


def test_a_target_lost_near_the_ground_is_the_final_approach():
    pl = PrecLand(P, land_speed=0.7, home_z=0.0)
    run(pl, 0.0, 3.0, [1.0, 0.5, 3.0], 3.0)
    low = 0.5 * P.PLD_FAPPR_ALT
    sp, speed = run(pl, 3.0, 3.0 + P.PLD_BTOUT + 0.2, [1.02, 0.5, low], low, target_until=3.0)
    assert pl.state == "final_approach" and speed == 0.7
    np.testing.assert_allclose(sp[0:2], [1.02, 0.5])             # no horizontal positioning


def test_opportunistic_without_a_target_lands_normally_at_once():
    pl = PrecLand(P, land_speed=0.7, home_z=0.0, required=False)
    sp, speed = pl.step(0.0, [2.0, 2.0, 3.0], 3.0)
    assert pl.state == "fallback" and speed == 0.7 and pl.searches == 0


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
