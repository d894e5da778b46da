"""mission.final_descent px4_precland flown in lockstep SITL (sitl_landing.yaml: the down camera
rendered, PX4's estimate) against tools/fake_px4.py: the search hands the descent to PX4's
PRECLAND, which lands on our LANDING_TARGET; with the target lost in the descent PX4 does what
its navigator does (start again where it is, search at PLD_SRCH_ALT, fall back to a normal
landing); a PRECLAND that PX4 refuses leaves the vehicle holding in OFFBOARD. The errors are
against the true pad, from the peer's HIL_STATE_QUATERNION (about 1 cm resolution)."""

import json

import numpy as np
import pytest

from vioquad_drake.config.scenario import load_scenario
from vioquad_drake.core.paths import DIAGRAMS_DIR

# 0.8 m from the pad: the pad is in view from the take-off on, so the search hands over at
# once; PX4 flies the approach and the descent (~13 s simulated in all).
NEAR_PAD = ["vehicle.mavlink.url=udpin:127.0.0.1:0", "vehicle.initial_position=[3.3, 3.6]",
            "mission.final_descent=px4_precland", "sensors.stereo.enabled=false"]


# What PX4 does with our LANDING_TARGET (or without it) does not depend on how the tag corners
# were made: the flights below get them projected (sensors.model measurement, the same pad
# estimator after them); the hand-off above is the one flown on rendered frames.
MEASURED = ["sensors.model=measurement"]


def scenario(*overrides):
    return load_scenario(DIAGRAMS_DIR / "sitl_landing.yaml", [*NEAR_PAD, *overrides])


def peer_events(peer_log: str) -> list:
    """(peer time, text) of tools/fake_px4.py --verbose."""
    out = []
    for line in peer_log.splitlines():
        if line.startswith("[fake_px4") and "] " in line:
            head, text = line.split("] ", 1)
            out.append((float(head.split()[-1]), text))
    return out


def reference_kinds(out) -> set:
    log = np.load(out / "log.npz")
    kinds = log["reference_kinds"]
    return {str(kinds[int(k)]) for k in log["reference"][:, 0]}


@pytest.mark.slow
@pytest.mark.timeout(400)      # lockstep: as slow as the machine
def test_the_search_hands_the_descent_to_px4s_precland_which_lands_on_the_pad(tmp_path):
    from vioquad_drake.stack.fly import fly
    summary, report = fly(scenario("duration=25.0"), tmp_path, spawn_peer=True, progress=False)
    assert report["lockstep"] and report["truth"] == "HIL_STATE_QUATERNION"
    modes = [m for _, m in summary["modes"]]
    assert modes[-3:] == ["search", "px4_precland", "landed"], modes
    assert summary["landed"] and summary["landing_error_m"] <= 0.10
    # PX4 flew it: its MPC_LAND_SPEED (0.7 m/s) at touchdown, and no landing plan of ours.
    assert summary["touchdown_speed_mps"] == pytest.approx(0.7, abs=0.1)
    assert "landing" not in reference_kinds(tmp_path)
    events = [text for _, text in peer_events((tmp_path / "peer.log").read_text())]
    precland = events.index("mode precland (commanded)")
    assert "precland: descend_above_target" in events[precland:]
    assert not any(e.startswith("mode ") for e in events[precland + 1:])   # PRECLAND to the end
    assert events.index("landed") > precland
    assert not any("running free" in e for e in events)       # every step waited for us
    assert any(text == "precland: accepted" for _, text in report["events"])
    why = [e["why"] for e in json.loads((tmp_path / "mission_events.json").read_text())]
    assert "PX4 in precland" in why and why[-1].startswith("PX4's land detector: landed")


def fly_in_process(tmp_path, overrides, params=None, estimate_healthy=True):
    """The same flight against a peer in a thread (its PX4 parameters set, its LANDING_TARGETs
    and exact truth kept); returns (summary, report, commander log, target times, truth)."""
    from tests.px4_peer_harness import link_and_peer
    from vioquad_drake.stack.fly import fly
    s = scenario(*overrides)
    with link_and_peer(s, peer_kwargs=dict(params=params, estimate_healthy=estimate_healthy),
                       lockstep=True) as (link, peer):
        targets, receive = [], peer.commander.on_landing_target
        peer.commander.on_landing_target = lambda t, p: (targets.append(t), receive(t, p))
        summary, report = fly(s, tmp_path, link=link, progress=False)
        truth = np.array([np.concatenate([[t], x[0:3]]) for t, x in peer.truth])
        return summary, report, list(peer.commander.log), targets, truth


def at(log, prefix, after=-np.inf):
    """Peer time of the first commander log entry starting with `prefix` after `after`."""
    return next(t for t, text in log if text.startswith(prefix) and t > after)


@pytest.mark.slow
@pytest.mark.timeout(500)
def test_a_target_lost_in_the_descent_is_what_px4_does_start_search_then_a_normal_landing(
        tmp_path):
    """The down camera blind from 7.9 s (0.3 s into PX4's descent) to the end: no more
    LANDING_TARGET. PLD_BTOUT after the last one PX4 starts again where it is (start 2 of
    1 + PLD_MAX_SRCH), holds that point 2 s, climbs to PLD_SRCH_ALT above home and searches
    PLD_SRCH_TOUT, then lands normally where it is; the mode is PRECLAND throughout. PX4's
    timeouts are shortened (PLD_BTOUT 1 s, PLD_SRCH_ALT 2.5 m, PLD_SRCH_TOUT 3 s) so that it
    all happens in 20 s."""
    from vioquad_drake._data.tools.px4_commander import Px4Params
    from vioquad_drake._data.tools.px4_precland import PrecLandParams
    pld = PrecLandParams(PLD_BTOUT=1.0, PLD_SRCH_ALT=2.5, PLD_SRCH_TOUT=3.0)
    summary, report, log, targets, truth = fly_in_process(
        tmp_path, ["duration=30.0", "controller.kind=geometric", *MEASURED,
                   "faults.tag_occlusions=[{start: 7.9, end: 1000.0}]"],
        params=Px4Params(precland=pld))
    t, z = truth[:, 0], truth[:, 3]
    epoch = report["epoch_s"]                                 # peer time at diagram time 0
    t_descend = at(log, "precland: descend_above_target")
    t_last = targets[-1]
    assert t_descend < 7.9 + epoch < t_last + 0.2             # blinded in the descent
    t_start = at(log, "precland: start (target lost in the descent; start 2 of 4)", t_last)
    t_search = at(log, "precland: search", t_start)
    t_fallback = at(log, "precland: fallback (search timed out)", t_search)
    t_landed = at(log, "landed", t_fallback)
    assert t_start - t_last == pytest.approx(pld.PLD_BTOUT, abs=0.05)
    assert t_search - t_start == pytest.approx(2.0, abs=0.05)
    assert t_fallback - t_search == pytest.approx(pld.PLD_SRCH_TOUT, abs=0.05)
    assert [text for _, text in log if text.startswith("mode ")][-1] == "mode precland (commanded)"
    home = z[0]
    z_lost = np.interp(t_start, t, z)
    assert 0.2 < z_lost - home < 1.2                          # lost well above the pad
    holding = (t > t_start + 0.5) & (t < t_search)
    assert np.ptp(z[holding]) < 0.15                          # the start point held
    searching = (t > t_search) & (t < t_fallback)
    assert np.max(z[searching]) == pytest.approx(home + pld.PLD_SRCH_ALT, abs=0.15)
    falling = (t > t_fallback + 1.0) & (z > home + 0.3)
    speed = -np.polyfit(t[falling], z[falling], 1)[0]
    assert speed == pytest.approx(0.7, abs=0.1)               # MPC_LAND_SPEED
    xy = truth[(t > t_landed), 1:3]
    xy_lost = [np.interp(t_start, t, truth[:, i]) for i in (1, 2)]
    assert np.max(np.linalg.norm(xy - xy_lost, axis=1)) < 0.1  # landed where it lost the pad
    assert summary["landed"] and summary["landing_error_m"] <= 0.10   # which was over the pad
    assert [m for _, m in summary["modes"]][-2:] == ["px4_precland", "landed"]


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_a_refused_precland_leaves_the_vehicle_holding_in_offboard(tmp_path):
    """PX4 without a local position refuses PRECLAND (TEMPORARILY_REJECTED): the interface asks
    again every command_retry_interval_s, the mission records it once, stays in px4_precland
    and the hold is flown where the search handed over."""
    summary, report, log, targets, truth = fly_in_process(
        tmp_path, ["duration=9.0", "controller.kind=geometric", *MEASURED],
        estimate_healthy=False)
    refused = [t for t, text in report["events"] if text.startswith("precland: rejected")]
    assert len(refused) >= 3 and np.all(np.diff(refused) >= 0.99)
    assert "precland refused: no local position" in [text for _, text in log]
    assert [text for _, text in log if text.startswith("mode ")] == ["mode offboard"]
    why = [e["why"] for e in json.loads((tmp_path / "mission_events.json").read_text())]
    assert sum("not in precland" in w for w in why) == 1
    assert [m for _, m in summary["modes"]][-1] == "px4_precland"
    t, p = truth[:, 0], truth[:, 1:4]
    held = t > at(log, "precland refused") + 2.0
    assert np.all(np.isfinite(p)) and np.ptp(p[held], axis=0).max() < 0.1
    assert p[held][-1, 2] == pytest.approx(1.5, abs=0.1)      # at the search altitude
