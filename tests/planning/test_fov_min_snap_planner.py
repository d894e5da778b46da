"""FovMinSnapPlanner as a Drake system: plans on a new request seq, keeps the previous reference
on failure, starts a replan with the current reference's acceleration, reports its solves."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.analysis import Simulator

from vioquad_drake.config.scenario import Scenario
from vioquad_drake.core.camera_model import CameraModel
from vioquad_drake.core.port_types import PadEstimate, PlanRequest
from vioquad_drake.planning.fov_min_snap_planner import FovMinSnapPlanner

PAD = np.array([4.0, 4.0, 0.0])


def state(r, v=(0.0, 0.0, 0.0), yaw=0.0):
    x = np.zeros(13)
    x[0:3], x[3:6] = r, v
    x[6:10] = [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
    return x


class Harness:
    def __init__(self):
        sc = Scenario()
        self.system = FovMinSnapPlanner(sc.planner, sc.search,
                                        CameraModel.from_camera_config(sc.sensors.down_camera),
                                        rest_height=0.1)
        self.simulator = Simulator(self.system)
        self.context = self.simulator.get_mutable_context()
        self.seq = 0
        self.set_state(state(PAD + [-0.3, -0.3, 1.5], [-1.0, 0.0, 0.0]))
        self.set_pad(PadEstimate(X_WA=RigidTransform(RollPitchYaw(0, 0, 1.2), PAD), t_last=0.0,
                                 visible=True, valid=True))
        self.system.GetInputPort("request").FixValue(self.context, PlanRequest())
        self.simulator.Initialize()

    def set_state(self, x):
        self.system.GetInputPort("state_estimate").FixValue(self.context, x)

    def set_pad(self, pad):
        self.system.GetInputPort("pad_estimate").FixValue(self.context, pad)

    def request(self, kind, advance=0.05):
        self.seq += 1
        t = self.context.get_time()
        self.system.GetInputPort("request").FixValue(
            self.context, PlanRequest(seq=self.seq, kind=kind, time=t))
        self.simulator.AdvanceTo(t + advance)
        return self.reference(), self.status()

    def reference(self):
        return self.system.GetOutputPort("reference").Eval(self.context)

    def status(self):
        return self.system.GetOutputPort("plan_status").Eval(self.context)


@pytest.fixture(scope="module")
def run():
    """One harness through a sequence of requests; each step's (reference, status) kept."""
    import vioquad_drake.planning.fov_min_snap_planner as planner_module
    # This start (moving away at 1 m/s) climbs to keep the pad in view, and the replan from
    # 0.5 s on climbs 0.8 m more than the plan's rest: the rising-regeneration rule would keep
    # the plan. Off here: this checks what an accepted replan is (its own test checks the rule).
    rule, planner_module.REGEN_MAX_RISE = planner_module.REGEN_MAX_RISE, np.inf
    try:
        return _run()
    finally:
        planner_module.REGEN_MAX_RISE = rule


def _run():
    h = Harness()
    steps = {"initial": (h.reference(), h.status())}
    steps["landing"] = h.request("landing")
    # Mid-plan, a replan through the system's own planning step (no Context): the state
    # estimate on the reference (as if tracked perfectly), the reference as current.
    ref = steps["landing"][0]
    t = ref.t0 + 0.5
    x, _ = ref.sample(t)
    steps["replan_time"] = t
    steps["replan"] = h.system.plan(t, PlanRequest(seq=99, kind="landing", time=t),
                                    np.concatenate([x, np.zeros(3)]),
                                    h.system.GetInputPort("pad_estimate").Eval(h.context), ref)
    # A start below the pad cannot be planned: the previous reference stays.
    h.set_state(state(PAD + [0.0, 0.0, -0.5]))
    steps["infeasible"] = h.request("landing")
    h.set_state(state(PAD + [-0.3, -0.3, 1.5]))
    h.set_pad(PadEstimate())
    steps["no_pad"] = h.request("landing")
    h.set_state(state([0.0, 0.0, 1.5], yaw=0.3))
    steps["search"] = h.request("search")
    steps["hold"] = h.request("hold")
    # The same seq again: nothing new is planned.
    before = h.system.summary_fields(h.context)["planner_solves"]
    h.simulator.AdvanceTo(h.context.get_time() + 0.1)
    steps["solves_after_idle"] = (before, h.system.summary_fields(h.context)["planner_solves"])
    steps["summary"] = h.system.summary_fields(h.context)
    steps["solve_ms"] = h.system.diagnostics.values(h.system, "solve_ms")
    return steps


def test_plans_landing_on_request(run):
    initial_ref, initial_status = run["initial"]
    assert initial_status.seq == 0 and not initial_status.success
    ref, status = run["landing"]
    assert status.seq == 1 and status.success and status.feasible and status.kind == "landing"
    assert ref.kind == "landing" and ref.uid != initial_ref.uid
    assert status.max_fov_violation_px == 0.0 and status.solve_ms > 0
    assert status.duration == pytest.approx(ref.duration)


def test_replan_starts_with_the_current_acceleration(run):
    old, _ = run["landing"]
    new, status = run["replan"]
    t = run["replan_time"]
    assert status.success and new.uid != old.uid and new.t0 == pytest.approx(t)
    pos_old, vel_old, acc_old, *_ = old.flat_outputs_extended(np.array([t]))
    pos_new, vel_new, acc_new, *_ = new.flat_outputs(np.array([t]))
    np.testing.assert_allclose(pos_new, pos_old, atol=1e-9)
    np.testing.assert_allclose(vel_new, vel_old, atol=1e-9)
    np.testing.assert_allclose(acc_new, acc_old, atol=1e-8)


def test_failure_keeps_the_previous_reference(run):
    replanned, _ = run["landing"]
    for step in ("infeasible", "no_pad"):
        ref, status = run[step]
        assert not status.success and status.message, step
        assert ref.uid == replanned.uid, step
    assert "pad" in run["no_pad"][1].message


def test_search_and_hold(run):
    ref, status = run["search"]
    assert status.success and ref.kind == "search"
    x, _ = ref.sample(ref.t0)
    np.testing.assert_allclose(x[0:3], [0.0, 0.0, 1.5], atol=1e-9)
    ref, status = run["hold"]
    assert status.success and ref.kind == "hold"


def test_summary_fields(run):
    before, after = run["solves_after_idle"]
    assert before == after
    summary = run["summary"]
    # In the Context: landing, infeasible (a plan was attempted) and search; no_pad and hold
    # plan nothing, and the replan through `plan` has no Context to record in.
    assert summary["planner_solves"] == 3 and len(run["solve_ms"]) == 3
    assert summary["planner_solve_ms_median"] > 0
    # the newest successful landing plan onto the pad: the first request's (at its time)
    assert summary["last_landing_plan_t"] == pytest.approx(run["landing"][0].t0)


def test_lands_at_the_nearest_pad_heading_within_the_envelope():
    """With the controller's envelope and the pad's four-fold symmetry, a pad turned by 3 rad
    is landed on turned by 3 - pi rad: the nearest equivalent heading; the plan keeps (4.21)."""
    from vioquad_drake.config.planner_config import flight_envelope
    from vioquad_drake.core.flatness import flat_to_state
    sc = Scenario()
    env = flight_envelope(sc.controller.pampc, 18.67)
    system = FovMinSnapPlanner(sc.planner, sc.search,
                               CameraModel.from_camera_config(sc.sensors.down_camera), 0.1,
                               envelope=env, heading_symmetry=4)
    pad = PadEstimate(X_WA=RigidTransform(RollPitchYaw(0, 0, 3.0), PAD), t_last=0.0,
                      visible=True, valid=True)
    ref, status = system.plan(0.0, PlanRequest(seq=1, kind="landing", time=0.0),
                              state(PAD + [0.2, 0.1, 1.2]), pad, None)
    assert status.success, status.message
    yaw_end = float(ref.yaw.value(ref.t0 + ref.duration)[0, 0])
    assert yaw_end == pytest.approx(3.0 - np.pi, abs=1e-9)
    t = np.linspace(ref.t0, ref.t0 + ref.duration, 2001)
    s = flat_to_state(*ref.flat_outputs(t))
    assert np.max(np.abs(s.omega[:, 2])) <= env.omega_z_max
    assert np.min(s.tau) >= env.tau_min and np.max(s.tau) <= env.tau_max


def test_an_alpha_wider_than_the_camera_is_refused_at_construction():
    import dataclasses
    sc = Scenario()
    wide = dataclasses.replace(sc.planner, alpha_y=0.9)      # the image's half width is 0.79
    with pytest.raises(ValueError, match="planner.alpha_y"):
        FovMinSnapPlanner(wide, sc.search, CameraModel.from_camera_config(sc.sensors.down_camera),
                          0.1)


def test_a_regeneration_rising_back_up_is_not_flown_while_the_current_plan_holds():
    """Near the pad a narrow down camera (fx = fy = 554) makes the certified rows ask a
    regeneration from 0.45 m, descending at 0.4 m/s 7 cm off the pad, to climb 0.6 m to keep
    the pad in view; regenerated at every 0.6 of a plan, the landing would never end (seen in
    a campaign: 65 s of bobbing at 0.4-0.6 m). While the plan being flown (from 1.5 m, whose
    rest at t = 2 s stays below 0.45 m) still certifies with the newest pad estimate, it is
    kept; once it does not, the rising plan is flown. (A replan that only continues the
    current plan's own climb is flown: test_replan_starts_with_the_current_acceleration.)"""
    import dataclasses
    from vioquad_drake.config.planner_config import flight_envelope
    from vioquad_drake.core.camera_model import down_camera_mount
    from vioquad_drake.planning.fov_min_snap_planner import REGEN_MAX_RISE, _rise
    sc = Scenario()
    base = CameraModel.from_camera_config(sc.sensors.down_camera)
    cam = CameraModel(dataclasses.replace(base.intrinsics, fx=554.0, fy=554.0),
                      down_camera_mount())
    system = FovMinSnapPlanner(sc.planner, sc.search, cam, 0.1,
                               envelope=flight_envelope(sc.controller.pampc, 18.67))
    pad = PadEstimate(X_WA=RigidTransform(RollPitchYaw(0, 0, 1.2), PAD), t_last=0.0,
                      visible=True, valid=True)
    low = state(PAD + [-0.059, 0.041, 0.45], [0.0, 0.0, -0.4])
    rising, first = system.plan(0.0, PlanRequest(seq=1, kind="landing", time=0.0), low, pad,
                                None)
    assert first.success and _rise(rising, 0.45) > 0.3, first.message
    current, status = system.plan(0.0, PlanRequest(seq=2, kind="landing", time=0.0),
                                  state(PAD + [-0.059, 0.041, 1.5]), pad, None)
    assert status.success and current.kind == "landing"
    # The rest of the plan being flown stays below where the regeneration would climb.
    assert _rise(rising, 0.45) > _rise(current, 0.45, 2.0) + 0.3
    ref, kept = system.plan(2.0, PlanRequest(seq=3, kind="landing", time=2.0), low, pad, current)
    assert ref is None and not kept.success and kept.current_plan_valid, kept.message
    assert kept.refused_family == "climb" and f"> {REGEN_MAX_RISE} m" in kept.message
    assert "kept the plan being flown, which still certifies" in kept.message
    moved = PadEstimate(X_WA=RigidTransform(RollPitchYaw(0, 0, 1.2), PAD + [0.4, 0.0, 0.0]),
                        t_last=2.0, visible=True, valid=True)
    low_moved = state(PAD + [0.341, 0.041, 0.45], [0.0, 0.0, -0.4])
    ref, flown = system.plan(2.0, PlanRequest(seq=4, kind="landing", time=2.0), low_moved,
                             moved, current)
    assert flown.success and ref is not None, flown.message
    assert _rise(ref, 0.45) > REGEN_MAX_RISE      # it rises, and is flown: the old plan fails


def test_the_first_plan_after_construction_loads_nothing():
    """Constructing the planner system warms up what its first plan needs: in a fresh process,
    a first plan that needs the exact QP solver imports no module (importing scipy.optimize
    alone took 0.3-0.7 s here, a stall of the control loop in real time)."""
    import subprocess
    import sys
    code = (
        "import sys, numpy as np\n"
        "from vioquad_drake.config.scenario import Scenario\n"
        "from vioquad_drake.core.camera_model import CameraModel\n"
        "from vioquad_drake.planning.fov_min_snap_planner import FovMinSnapPlanner\n"
        "from vioquad_drake.planning.landing_planner import plan_landing\n"
        "s = Scenario()\n"
        "cam = CameraModel.from_camera_config(s.sensors.down_camera)\n"
        "FovMinSnapPlanner(s.planner, s.search, cam, 0.1)\n"
        "before = set(sys.modules)\n"
        "p = plan_landing(0.0, [3.4, 4.0, 1.5], [-0.7, 0.0, 0.0], np.zeros(3), 0.3,\n"
        "                 [4.0, 4.0, 0.0], 0.3, np.zeros(3), s.planner, cam, 0.1)\n"
        "assert p.solves > 0, p.message\n"
        "print(sorted(set(sys.modules) - before))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]", out.stdout
