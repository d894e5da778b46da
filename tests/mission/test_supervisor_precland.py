"""mission.final_descent px4_precland in the supervisor's state machine: the pad found with a
converged estimate hands the descent to PX4 once (LAND_PRECISION, one hold plan, then no
more plans); PX4's land detector ends it `landed`; a refused or abandoned PRECLAND, a dead
state source or the time limit are events or nothing, never a take-back."""

import numpy as np
import pytest

from tests.mission.test_supervisor_logic import DT, airborne_search, config, pad, state
from vioquad_drake.core.port_types import GOTO, LAND_PRECISION, VehicleStatus
from vioquad_drake.mission.landing_supervisor import vehicle_command
from vioquad_drake.mission.supervisor_logic import (PRECLAND_ACCEPT_S, PRECLAND_PAD_STD_M,
                                                    PRECLAND_SIGHTING_S, SOURCE_INERTIAL,
                                                    SOURCE_PAD_RELATIVE)

FLYING = dict(armed=True, landed=False)


def converged_pad(t, std=0.01):
    p = pad(t_last=t)
    p.covariance = np.diag([1e-4] * 3 + [std ** 2] * 3)
    return p


def searching():
    f = airborne_search(config(final_descent="px4_precland"))
    f.vehicle = VehicleStatus(mode="offboard", **FLYING)
    return f


def see_pad(f, seconds, std=0.01):
    """The pad in view, a detection every step, for `seconds`."""
    end = f.t + seconds
    while f.t < end - 1e-9:
        f.pad = converged_pad(f.t, std)
        f.step()


def handed_over():
    f = searching()
    f.x = state([3.5, 3.8, 1.5], v=(0.6, 0.0, 0.0))
    see_pad(f, PRECLAND_SIGHTING_S + 2 * DT)
    assert f.mem.mode == "px4_precland"
    return f


def test_the_pad_found_hands_the_descent_to_px4_once_and_nothing_is_planned_after():
    f = searching()
    seq = f.request.seq
    f.x = state([3.5, 3.8, 1.5], v=(0.6, 0.0, 0.0))
    see_pad(f, PRECLAND_SIGHTING_S - 2 * DT)
    assert f.mem.mode == "search" and f.request.seq == seq    # no FOV checks: no planner
    see_pad(f, 4 * DT)
    assert f.mem.mode == "px4_precland" and "PX4's precision landing" in f.mem.log[-1][2]
    # One request at the hand-off: a hold where a brake from 0.6 m/s would stop.
    assert f.request.seq == seq + 1 and f.request.kind == GOTO
    np.testing.assert_allclose(f.request.target[0:3], [3.5 + 0.36 / 3.0, 3.8, 1.5])
    assert vehicle_command(f.mem) == [1.0, 1.0, LAND_PRECISION]
    f.answer(duration=1.0)
    f.vehicle = VehicleStatus(mode="precland", **FLYING)
    for _ in range(300):                        # 6 s of PX4 flying, the pad in and out of view
        f.pad = converged_pad(f.t) if int(f.t * 2) % 2 else f.pad
        f.x = state([4.0, 4.0, max(0.1, f.x[2] - 0.7 * DT)])
        f.step()
    assert f.mem.mode == "px4_precland" and f.request.seq == seq + 1
    assert vehicle_command(f.mem) == [1.0, 1.0, LAND_PRECISION]
    assert [why for _, _, why in f.mem.log].count("PX4 in precland") == 1


def test_no_hand_over_before_the_pad_estimate_has_converged():
    f = searching()
    see_pad(f, 2.0, std=2 * PRECLAND_PAD_STD_M)
    assert f.mem.mode == "search"
    see_pad(f, PRECLAND_SIGHTING_S + 2 * DT)
    assert f.mem.mode == "px4_precland"


def test_a_lone_sighting_does_not_hand_over():
    f = searching()
    for _ in range(5):                          # seen for 2 steps, then 0.4 s out of view
        see_pad(f, 2 * DT)
        f.step(20)
    assert f.mem.mode == "search"


def test_px4s_land_detector_ends_it_landed():
    f = handed_over()
    f.vehicle = VehicleStatus(mode="precland", **FLYING)
    f.step(50)
    f.x = state([4.02, 4.0, 0.1])
    f.vehicle = VehicleStatus(mode="precland", armed=True, landed=True)
    f.step()
    assert f.mem.mode == "landed" and not f.mem.armed
    assert "land detector" in f.mem.log[-1][2] and "0.02 m from the pad" in f.mem.log[-1][2]
    assert vehicle_command(f.mem)[0] == 0.0                   # motors off: the vehicle disarms


@pytest.mark.parametrize("z, ending", [(0.1, "landed"), (1.2, "aborted")])
def test_a_disarm_is_landed_on_the_ground_and_aborted_in_the_air(z, ending):
    f = handed_over()
    f.x = state([4.0, 4.0, z])
    f.vehicle = VehicleStatus(mode="precland", armed=False, landed=False)
    f.step()
    assert f.mem.mode == ending


def test_a_refused_precland_is_one_event_and_the_hold_is_flown():
    f = handed_over()
    seq = f.request.seq
    f.answer(duration=1.0)
    f.run_until(f.t + PRECLAND_ACCEPT_S + 3.0)               # PX4 stays in OFFBOARD
    refusals = [why for _, _, why in f.mem.log if "not in precland" in why]
    assert len(refusals) == 1 and "still offboard" in refusals[0]
    assert f.mem.mode == "px4_precland" and f.request.seq == seq
    assert f.mem.plan_ok                                     # the controller flies the hold
    assert vehicle_command(f.mem) == [1.0, 1.0, LAND_PRECISION]   # and PRECLAND is asked for


def test_px4_leaving_precland_is_an_event_and_the_mission_watches_on():
    f = handed_over()
    f.vehicle = VehicleStatus(mode="precland", **FLYING)
    f.step(10)
    f.vehicle = VehicleStatus(mode="land", **FLYING)          # a failsafe, or a pilot
    f.step(100)
    assert f.mem.mode == "px4_precland"
    left = [why for _, _, why in f.mem.log if "left precland" in why]
    assert left == ["PX4 left precland for land: watching, PX4 lands on its own"]
    f.vehicle = VehicleStatus(mode="land", armed=True, landed=True)
    f.step()
    assert f.mem.mode == "landed"


def test_neither_a_dead_state_source_nor_the_time_limit_takes_the_vehicle_back():
    f = handed_over()
    seq = f.request.seq
    f.vehicle = VehicleStatus(mode="precland", estimate_ok=True, **FLYING)
    for source in (SOURCE_INERTIAL, SOURCE_PAD_RELATIVE):
        f.source = source
        f.step(20)
        assert f.mem.mode == "px4_precland"
    f.run_until(f.cfg.time_limit + 1.0)
    assert f.mem.mode == "px4_precland" and f.request.seq == seq
