"""Every transition of the landing supervisor's state machine, with synthetic inputs (failure
paths included); the answers to landing regenerations are the real planner's PlanStatus. The
LeafSystem wrapper is tested in test_landing_supervisor.py."""

import dataclasses

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw

from vioquad_drake.config.scenario import Scenario
from vioquad_drake.core.port_types import GRAVITY, PadEstimate, PlanStatus, VehicleStatus
from vioquad_drake.mission.landing_supervisor import vehicle_command
from vioquad_drake.mission.supervisor_logic import (SLOW_DOWN_DECEL, SOURCE_INERTIAL,
                                                    SOURCE_NOT_READY, SOURCE_PAD_RELATIVE,
                                                    SOURCE_PRIMARY, SupervisorConfig,
                                                    SupervisorInputs, SupervisorMemory,
                                                    supervisor_step)

DT = 0.02


def config(**overrides):
    scenario = Scenario()
    for k, v in overrides.items():
        setattr(scenario.mission, k, v)
    return SupervisorConfig.from_configs(scenario.mission, scenario.planner, scenario.search, rest_height=0.1, camera_p_BC=[0, 0, -0.05])


def state(p, v=(0, 0, 0)):
    return np.concatenate([p, v, [1, 0, 0, 0], [0, 0, 0]]).astype(float)


def pad(t_last, visible=True, valid=True, position=(4.0, 4.0, 0.0)):
    return PadEstimate(X_WA=RigidTransform(RollPitchYaw(0, 0, 1.2), list(position)),
                       t_last=t_last, visible=visible, valid=valid)


class Flight:
    """Drives supervisor_step like the LeafSystem does, answering plan requests itself."""

    def __init__(self, cfg=None):
        self.cfg = cfg or config()
        self.mem = SupervisorMemory()
        self.t = 0.0
        self.x = state([0, 0, 0.1])
        self.pad = PadEstimate()
        self.plan = PlanStatus()
        self.source = SOURCE_PRIMARY
        self.tau = GRAVITY
        self.vehicle = VehicleStatus(armed=False, landed=True)

    def answer(self, success=True, duration=2.0, feasible=True, message="ok"):
        """The planner answers the newest request."""
        r = self.mem.request
        self.plan = PlanStatus(seq=r.seq, success=success, feasible=feasible, t=self.t,
                               kind=r.kind, duration=duration, message=message)

    def answer_with(self, status):
        """The planner's own status for the newest request (as FovMinSnapPlanner made it)."""
        r = self.mem.request
        self.plan = dataclasses.replace(status, seq=r.seq, t=self.t, kind=r.kind)

    def step(self, n=1):
        for _ in range(n):
            inp = SupervisorInputs(t=self.t, x=self.x, pad=self.pad, plan=self.plan,
                                   vehicle=self.vehicle, tau_command=self.tau, source=self.source)
            self.mem = supervisor_step(self.mem, inp, self.cfg, DT)
            self.t += DT
        return self.mem.mode

    def run_until(self, t):
        while self.t < t - 1e-9:
            self.step()
        return self.mem.mode

    @property
    def request(self):
        return self.mem.request


def airborne_search(cfg=None):
    f = Flight(cfg)
    f.step()
    assert f.mem.mode == "idle"                               # waits for the start delay
    f.run_until(1.0 + DT)
    assert f.mem.mode == "takeoff" and f.mem.armed
    assert f.request.kind == "takeoff" and f.request.target[2] == pytest.approx(1.5)
    f.answer(duration=3.0)
    f.x = state([0, 0, 1.5])
    f.step()
    f.run_until(f.t + 3.6)
    assert f.mem.mode == "search" and f.request.kind == "search"
    f.answer(duration=30.0)
    f.step()
    return f


def landing_from_search():
    """Searching, the pad seen, a feasible 4 s landing plan: landing."""
    f = airborne_search()
    f.pad = pad(t_last=f.t)
    f.step()
    f.answer(duration=4.0)
    f.step()
    assert f.mem.mode == "landing"
    return f


def test_idle_waits_for_the_estimator():
    f = Flight()
    f.source = SOURCE_NOT_READY
    f.run_until(3.0)
    assert f.mem.mode == "idle" and not f.mem.armed
    f.source = SOURCE_PRIMARY
    f.step(2)
    assert f.mem.mode == "takeoff"


def test_nominal_flow_to_landed():
    f = airborne_search()
    f.pad = pad(t_last=f.t - 0.5)                  # an old detection does not count
    f.step()
    assert f.mem.mode == "search"
    f.pad = pad(t_last=f.t)
    f.step()
    assert f.mem.mode == "search" and f.request.kind == "landing"   # the FOV check + plan
    f.answer(duration=4.0)
    f.step()
    assert f.mem.mode == "landing"
    seq = f.request.seq
    # Regeneration at 0.6 of the plan while t_dur > 0.6 s (camera 1 m above the pad).
    f.x = state([4, 4, 1.05], [0, 0, -0.3])
    for _ in range(int(0.6 * 4.0 / DT) + 2):
        f.pad = pad(t_last=f.t)
        f.step()
    assert f.request.seq == seq + 1 and f.request.kind == "landing"
    assert f.mem.mode == "landing"
    f.answer(duration=3.0)
    f.step()
    # Low down (t_dur < 0.6 s): no more regeneration.
    f.x = state([4, 4, 0.2], [0, 0, -0.3])
    seq = f.request.seq
    for _ in range(200):
        f.pad = pad(t_last=f.t)
        f.step()
    assert f.request.seq == seq
    # Touchdown: stopped, thrust below hover for 0.1 s -> motors off.
    f.x, f.tau = state([4, 4, 0.1]), 0.7 * GRAVITY
    f.step(6)
    assert f.mem.mode == "landed" and not f.mem.armed
    assert [m for _, m, _ in f.mem.log] == ["takeoff", "search", "landing", "landed"]


def test_infeasible_check_keeps_searching_then_recentres():
    f = airborne_search()
    for _ in range(int(1.0 / DT) + 5):      # the pad stays in view, every check infeasible
        f.pad = pad(t_last=f.t)
        f.step()
        if f.mem.request.kind == "landing" and f.mem.awaiting:
            assert f.mem.mode == "search"     # the search goes on meanwhile
            f.answer(success=False, feasible=False, message="infeasible start")
    assert f.mem.mode == "recenter" and f.request.kind == "goto"
    assert f.request.target[:2] == pytest.approx((4.0, 4.0))
    f.answer(duration=2.0)
    f.step()
    f.run_until(f.t + 2.6)
    f.pad = pad(t_last=f.t)
    f.step()
    assert f.mem.mode == "plan_landing"


def test_feasible_on_a_later_check_lands_from_the_search():
    f = airborne_search()
    f.pad = pad(t_last=f.t)
    f.step()
    f.answer(success=False, feasible=False, message="infeasible start")
    f.run_until(f.t + 0.12)
    f.pad = pad(t_last=f.t)
    f.step()
    assert f.mem.awaiting and f.request.kind == "landing"     # checked again
    f.answer(duration=4.0)
    f.step()
    assert f.mem.mode == "landing"


def test_pad_lost_climbs_then_aborts_after_the_retries():
    f = landing_from_search()
    for attempt in range(f.cfg.max_retries):
        f.x = state([4, 4, 1.0])
        f.run_until(f.t + f.cfg.pad_lost_timeout + 0.1)
        assert f.mem.mode == "regain_view", attempt
        assert f.request.kind == "goto" and f.request.target[2] == pytest.approx(1.5)
        f.answer(duration=2.0)
        f.pad = pad(t_last=f.t)
        f.step()
        assert f.mem.mode == "plan_landing"
        f.answer(duration=4.0)
        f.step()
        assert f.mem.mode == "landing"
    f.run_until(f.t + f.cfg.pad_lost_timeout + 0.1)
    assert f.mem.mode == "abort_land"
    assert f.request.kind == "landing" and f.request.target[:3] == pytest.approx((4, 4, 0))
    f.answer(duration=3.0)
    f.x, f.tau = state([4, 4, 0.1]), 0.7 * GRAVITY
    f.step(6)
    assert f.mem.mode == "aborted" and not f.mem.armed


def test_search_without_a_pad_repeats_then_aborts():
    f = airborne_search()
    f.cfg.search_repeats = 1
    f.run_until(f.t + 30.1)
    assert f.mem.mode == "search" and f.request.reverse      # the second pass, backwards
    f.answer(duration=30.0)
    f.step()
    f.run_until(f.t + 30.1)
    assert f.mem.mode == "abort_land"


def test_vio_failure_with_the_pad_in_view_flies_on_the_pad_relative_pose():
    f = landing_from_search()
    seq = f.request.seq
    f.source = SOURCE_PAD_RELATIVE
    f.step()
    assert f.mem.mode == "fallback_pad_relative"
    assert f.request.seq == seq + 1 and f.request.kind == "landing"   # replanned on the new source
    f.answer(duration=3.0)
    f.step(3)
    assert f.mem.mode == "fallback_pad_relative"
    f.x, f.tau = state([4, 4, 0.1]), 0.7 * GRAVITY
    f.step(6)
    assert f.mem.mode == "landed"


def test_dead_estimate_levels_and_descends():
    f = airborne_search()
    f.source = SOURCE_INERTIAL
    f.step()
    assert f.mem.mode == "fallback_descend"
    f.step(50)
    assert f.mem.mode == "fallback_descend" and f.mem.armed      # never holds, keeps sinking
    f.x, f.tau = state([1, 1, 0.1]), 0.7 * GRAVITY
    f.step(6)
    assert f.mem.mode == "aborted" and not f.mem.armed


def px4_search(estimate_ok=True):
    """Searching on PX4 over MAVLink (autopilot_land), PX4's own estimate as given."""
    f = airborne_search()
    f.cfg.autopilot_land = True
    f.vehicle = VehicleStatus(armed=True, mode="offboard", landed=False, estimate_ok=estimate_ok)
    return f


def test_dead_estimate_on_px4_with_a_healthy_estimate_hands_the_landing_to_px4():
    f = px4_search()
    assert not f.mem.land
    f.source = SOURCE_INERTIAL
    f.step()
    assert f.mem.mode == "autopilot_land" and f.mem.land and f.mem.armed
    assert "autopilot lands" in f.mem.log[-1][2]
    # PX4's estimate failing too changes nothing here: PX4's own failsafe descends in LAND.
    f.vehicle = dataclasses.replace(f.vehicle, mode="land", estimate_ok=False)
    f.source = SOURCE_PRIMARY                        # nor does the VIO coming back
    f.step(50)
    assert f.mem.mode == "autopilot_land" and f.mem.land and f.mem.armed
    # Touchdown by PX4's land detector (armed, landed) ends the mission off the pad.
    assert vehicle_command(f.mem) == [1.0, 1.0, 1.0]     # LandingSupervisor's output
    f.vehicle = dataclasses.replace(f.vehicle, landed=True)
    f.step(6)
    assert f.mem.mode == "aborted" and not f.mem.armed and f.mem.land
    assert vehicle_command(f.mem) == [0.0, 1.0, 1.0]


def test_px4_landing_and_disarming_itself_ends_the_mission():
    f = px4_search()
    f.source = SOURCE_INERTIAL
    f.step()
    assert f.mem.mode == "autopilot_land"
    f.vehicle = dataclasses.replace(f.vehicle, mode="land", armed=False, landed=True)
    f.step()
    assert f.mem.mode == "aborted" and not f.mem.armed


def test_dead_estimate_on_px4_with_an_unhealthy_estimate_descends_blind():
    f = px4_search(estimate_ok=False)
    f.source = SOURCE_INERTIAL
    f.step(10)
    assert f.mem.mode == "fallback_descend" and not f.mem.land
    # PX4's estimate reported healthy later in the descent: PX4 lands instead.
    f.vehicle = dataclasses.replace(f.vehicle, estimate_ok=True)
    f.step()
    assert f.mem.mode == "autopilot_land" and f.mem.land


def test_dead_estimate_in_simulation_descends_blind_whatever_the_status_says():
    f = airborne_search()                            # SimVehicle: autopilot_land False
    assert not f.cfg.autopilot_land
    f.vehicle = VehicleStatus(armed=True, mode="offboard", landed=False, estimate_ok=True)
    f.source = SOURCE_INERTIAL
    f.step(10)
    assert f.mem.mode == "fallback_descend" and not f.mem.land


def test_a_failed_takeoff_plan_aborts():
    f = Flight()
    f.run_until(1.0 + DT)
    f.answer(success=False, message="no plan")
    f.step()
    assert f.mem.mode == "abort_land"


def test_time_limit_aborts():
    f = airborne_search()
    f.cfg.time_limit = f.t + 1.0
    f.run_until(f.t + 1.1)
    assert f.mem.mode == "abort_land"


@pytest.fixture(scope="module")
def regenerations():
    """Real planner answers to a landing regeneration 1 s into a certified plan, from a state
    estimate that jumped 1.3 m sideways (its start cannot be certified): with the pad estimate
    where it was (the plan being flown still certifies), and with the pad estimate moved 1.2 m
    (it no longer does)."""
    from vioquad_drake.config.planner_config import flight_envelope
    from vioquad_drake.core.camera_model import CameraModel
    from vioquad_drake.core.port_types import PlanRequest
    from vioquad_drake.planning.fov_min_snap_planner import FovMinSnapPlanner
    sc = Scenario()
    planner = FovMinSnapPlanner(sc.planner, sc.search,
                                CameraModel.from_camera_config(sc.sensors.down_camera), 0.1,
                                envelope=flight_envelope(sc.controller.pampc, 18.67))
    here = pad(t_last=0.0)
    ref, status = planner.plan(0.0, PlanRequest(seq=1, kind="landing", time=0.0),
                               state([4.3, 4.2, 1.5]), here, None)
    assert status.success, status.message
    t = 1.0
    jumped = state(ref.sample(t)[0][0:3] + [1.3, 0.0, 0.0])
    out = {}
    for name, estimate in (("pad kept", pad(t_last=t)),
                           ("pad moved", pad(t_last=t, position=(2.8, 4.0, 0.0)))):
        new, st = planner.plan(t, PlanRequest(seq=2, kind="landing", time=t), jumped, estimate,
                               ref)
        assert new is None and not st.success and st.refused_family, st.message
        out[name] = st
    return out


def regenerating(height=1.05):
    """Landing, the pad in view, until the regeneration is requested."""
    f = landing_from_search()
    f.x = state([4, 4, height], [0, 0, -0.3])
    for _ in range(int(0.6 * 4.0 / DT) + 2):
        f.pad = pad(t_last=f.t)
        f.step()
    assert f.mem.awaiting and f.request.kind == "landing"
    return f


def test_failed_regeneration_with_a_valid_plan_flies_on(regenerations):
    """The regeneration is refused, but the plan being flown still certifies with the newest
    pad estimate: fly on, and regenerate again later (no recentring, no retry used)."""
    status = regenerations["pad kept"]
    assert status.current_plan_valid and "still certifies" in status.message
    f = regenerating()
    f.answer_with(status)
    f.step()
    assert f.mem.mode == "landing" and not f.mem.awaiting and f.mem.retries == 0
    assert f.mem.plan_ok                       # the current reference is still the one flown
    for _ in range(int(0.6 * 4.0 / DT) + 2):
        f.pad = pad(t_last=f.t)
        f.step()
    assert f.mem.awaiting and f.request.kind == "landing" and f.mem.mode == "landing"


def test_failed_regeneration_with_the_plan_no_longer_valid_recentres(regenerations):
    """The pad estimate moved: the flown plan's rows no longer hold, so it no longer leads to
    the pad in view: recentre above the pad and plan again."""
    status = regenerations["pad moved"]
    assert not status.current_plan_valid and "no longer certifies" in status.message
    f = regenerating()
    f.answer_with(status)
    f.step()
    assert f.mem.mode == "recenter" and f.request.kind == "goto" and f.mem.recoveries == 1


STOP_X = 3.5 + 1.7 ** 2 / (2 * SLOW_DOWN_DECEL)     # where braking ends


@pytest.fixture(scope="module")
def fast_approach():
    """Real planner answers: 1.0 m above the ground, 0.5 m short of the pad and flying at it at
    1.7 m/s, the certified plan is refused (its deceleration tilts the camera off the pad: the
    plan that keeps it in view climbs more than max_climb); stopped where braking at
    SLOW_DOWN_DECEL ends (0.963 m on, 0.463 m past the pad), from rest it is certified."""
    from vioquad_drake.config.planner_config import flight_envelope
    from vioquad_drake.core.camera_model import CameraModel
    from vioquad_drake.core.port_types import PlanRequest
    from vioquad_drake.planning.fov_min_snap_planner import FovMinSnapPlanner
    sc = Scenario()
    planner = FovMinSnapPlanner(sc.planner, sc.search,
                                CameraModel.from_camera_config(sc.sensors.down_camera), 0.1,
                                envelope=flight_envelope(sc.controller.pampc, 18.67))
    request = PlanRequest(seq=1, kind="landing", time=0.0)
    _, fast = planner.plan(0.0, request, state([3.5, 4.0, 1.0], [1.7, 0, 0]), pad(0.0), None)
    assert not fast.success and fast.refused_family, fast.message
    _, stopped = planner.plan(0.0, request, state([STOP_X, 4.0, 1.0]), pad(0.0), None)
    assert stopped.success, stopped.message
    return fast, stopped


def test_a_plan_refused_at_speed_brakes_then_lands_from_rest(fast_approach):
    refused, accepted = fast_approach
    f = regenerating()
    f.x = state([3.5, 4.0, 1.0], [1.7, 0, 0])
    f.pad = pad(t_last=f.t)
    f.answer_with(dataclasses.replace(refused, current_plan_valid=False))
    f.step()
    assert f.mem.mode == "slow_down" and f.request.kind == "goto" and f.mem.recoveries == 1
    assert f.request.target[:3] == pytest.approx((STOP_X, 4.0, 1.0), abs=1e-6)
    f.answer(duration=2.0)
    f.x = state([STOP_X, 4.0, 1.0])
    for _ in range(int(2.6 / DT)):
        f.pad = pad(t_last=f.t)
        f.step()
    assert f.mem.mode == "plan_landing" and f.request.kind == "landing"
    f.answer_with(accepted)
    f.step()
    assert f.mem.mode == "landing" and f.mem.recoveries == 0


def test_slowly_or_with_the_pad_out_of_view_a_refusal_recentres(fast_approach):
    refused, _ = fast_approach
    f = regenerating()
    f.x = state([3.5, 4.0, 1.0], [0.2, 0, -0.3])
    f.pad = pad(t_last=f.t)
    f.answer_with(dataclasses.replace(refused, current_plan_valid=False))
    f.step()
    assert f.mem.mode == "recenter"
    # Braking, then the pad is not seen at the stop: recentre above its estimate.
    f = regenerating()
    f.x = state([3.5, 4.0, 1.0], [1.5, 0, 0])
    f.pad = pad(t_last=f.t)
    f.answer_with(dataclasses.replace(refused, current_plan_valid=False))
    f.step()
    assert f.mem.mode == "slow_down"
    f.answer(duration=2.0)
    f.pad = pad(t_last=f.t - 1.0, visible=False)
    f.run_until(f.t + 2.6)
    assert f.mem.mode == "recenter" and f.request.target[:2] == pytest.approx((4.0, 4.0))


def test_refusals_in_a_row_abort_after_the_retries(fast_approach):
    refused, _ = fast_approach
    f = regenerating()
    f.x = state([3.5, 4.0, 1.0])
    for attempt in range(f.cfg.max_retries):
        f.pad = pad(t_last=f.t)
        f.answer_with(dataclasses.replace(refused, current_plan_valid=False))
        f.step()
        assert f.mem.mode == "recenter" and f.mem.recoveries == attempt + 1
        f.answer(duration=2.0)
        for _ in range(int(2.6 / DT)):
            f.pad = pad(t_last=f.t)
            f.step()
        assert f.mem.mode == "plan_landing"
    f.answer_with(refused)
    f.step()
    assert f.mem.mode == "abort_land" and "retries used" in f.mem.log[-1][2]


def test_moving_pad_is_replanned_often():
    f = airborne_search()
    moving = PadEstimate(X_WA=pad(0.0).X_WA, v_W=np.array([0.3, 0.0, 0.0]), t_last=f.t,
                         visible=True, valid=True)
    f.pad = moving
    f.step()
    f.answer(duration=4.0)
    f.step()
    seq = f.request.seq
    f.x = state([4, 4, 1.05], [0.3, 0, -0.3])
    for _ in range(int(0.5 / DT) + 2):              # 0.5 s, far less than 0.6 of 4 s
        f.pad = PadEstimate(X_WA=moving.X_WA, v_W=moving.v_W, t_last=f.t, visible=True,
                            valid=True)
        f.step()
    assert f.request.seq == seq + 1 and f.mem.mode == "landing"


@pytest.mark.parametrize("duration, descent, regenerates",
                         [(1.35, 0.0, False), (1.35, 0.1, True), (4.0, 0.0, True)])
def test_near_a_plans_end_regeneration_needs_the_vehicle_to_have_come_down(duration, descent,
                                                                           regenerates):
    """0.5 m above the pad the thesis's t_dur still allows a regeneration, and at 0.6 of a
    1.35 s plan only 0.54 s of it is left (< regen_min_tdur). If the vehicle has not come down
    since the plan began, the plan is flown to its end: a narrow camera's regenerations near
    the pad first hold height, and regenerating each before the vehicle had followed its
    descent held a campaign run at 0.35-0.58 m for 60 s. Having come down 0.1 m, or with 4 s
    of plan, it regenerates at 0.6 of the plan as before (the last regenerations near the pad
    refine the touchdown point)."""
    from vioquad_drake.planning.time_allocation import thesis_duration
    f = airborne_search()
    f.pad = pad(t_last=f.t)
    f.x = state([4, 4, 0.5 + descent])
    f.step()
    f.answer(duration=duration)
    f.step()
    assert f.mem.mode == "landing"
    seq = f.request.seq
    f.x = state([4, 4, 0.5])
    cfg = f.cfg
    assert thesis_duration(0.5 + cfg.camera_p_BC[2], 0.0, cfg.s_base, cfg.mu) > cfg.regen_min_tdur
    for _ in range(int(0.6 * duration / DT) + 3):
        f.pad = pad(t_last=f.t)
        f.step()
    assert (f.request.seq == seq + 1) == regenerates and f.mem.mode == "landing"
