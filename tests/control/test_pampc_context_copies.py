"""What Pampc and the planner decide is in the Context: two copies of a Context taken mid-flight,
stepped one after the other on the same systems, fly the same trajectory and each counts its
own plans. (Pampc's OSQP warm start, the multipliers and rho, used to stay on the System: the
second copy then started from the first copy's last solve.)"""

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import InitializeParams, Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantValueSource, MatrixGain

from vioquad_drake.control.pampc import Pampc
from vioquad_drake.core.port_types import PlanRequest
from vioquad_drake.planning.fov_min_snap_planner import FovMinSnapPlanner
from vioquad_drake.vehicle.quadrotor_rate_model import QuadrotorRateModel

from tests.pampc_harness import (CAMERA, LANDING_START, REST_HEIGHT, SCENARIO, TAU_MAX, model_state,
                                 pad_estimate)

T_COPY, T_REPLAN, T_COMPARE, T_FIRST_ON = 0.3, 0.6, 1.0, 1.6
STEP = 0.02


class LandingRequests(LeafSystem):
    """A landing request from the start, a new one (a replan) from `t_replan`."""

    def __init__(self, t_replan: float):
        super().__init__()
        self.DeclareAbstractOutputPort(
            "request", lambda: AbstractValue.Make(PlanRequest()),
            lambda c, out: out.set_value(PlanRequest(seq=1 if c.get_time() < t_replan else 2,
                                                     kind="landing")))


def landing_loop():
    """Planner and Pampc around the rate model (2.1), the true state as the estimate and the
    true pad as the pad estimate."""
    b = DiagramBuilder()
    model = b.AddSystem(QuadrotorRateModel(initial_state=model_state(LANDING_START)))
    pampc = b.AddSystem(Pampc(SCENARIO.controller.pampc, TAU_MAX, CAMERA))
    planner = b.AddSystem(FovMinSnapPlanner(SCENARIO.planner, SCENARIO.search, CAMERA,
                                            REST_HEIGHT, initial_position=LANDING_START))
    estimate = b.AddSystem(MatrixGain(np.vstack([np.eye(10), np.zeros((3, 10))])))
    pad = b.AddSystem(ConstantValueSource(AbstractValue.Make(pad_estimate())))
    b.Connect(model.get_output_port(), estimate.get_input_port())
    for system in (pampc, planner):
        b.Connect(estimate.get_output_port(), system.GetInputPort("state_estimate"))
        b.Connect(pad.get_output_port(), system.GetInputPort("pad_estimate"))
    requests = b.AddSystem(LandingRequests(T_REPLAN))
    b.Connect(requests.get_output_port(), planner.GetInputPort("request"))
    b.Connect(planner.GetOutputPort("reference"), pampc.GetInputPort("reference"))
    b.Connect(pampc.GetOutputPort("control"), model.get_input_port())
    return b.Build(), model, planner


def fly_on(diagram, model, context, t_end):
    """Continue `context` (no re-initialisation) to t_end; the model's states up to
    T_COMPARE, every STEP."""
    simulator = Simulator(diagram, context)
    simulator.Initialize(InitializeParams(suppress_initialization_events=True))
    states = []
    for t in np.arange(T_COPY + STEP, t_end + 1e-9, STEP):
        simulator.AdvanceTo(t)
        if t <= T_COMPARE + 1e-9:
            states.append(model.GetMyContextFromRoot(context).get_continuous_state_vector()
                          .CopyToVector())
    return np.array(states)


@pytest.fixture(scope="module")
def copies():
    diagram, model, planner = landing_loop()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(T_COPY)
    first, second = simulator.get_context().Clone(), simulator.get_context().Clone()
    # The first copy flies on past the comparison window, so the systems' last solve is far
    # from where the second copy starts.
    first_states = fly_on(diagram, model, first, T_FIRST_ON)
    second_states = fly_on(diagram, model, second, T_COMPARE)
    return dict(planner=planner, contexts=(first, second), states=(first_states, second_states))


def test_copies_of_a_context_fly_the_same_trajectory(copies):
    first, second = copies["states"]
    assert len(first) == len(second) == round((T_COMPARE - T_COPY) / STEP)
    # The replan inside the window moved the vehicle: this compares flight, not hover.
    assert np.linalg.norm(first[-1, 0:3] - first[0, 0:3]) > 0.05
    # The same up to rounding (OSQP rescales updated data from its previous scaling, a few
    # ulp); a warm start left on the System differs by ~3e-13 here.
    np.testing.assert_allclose(second, first, rtol=0.0, atol=1e-14)


def test_each_copy_counts_its_own_plans(copies):
    planner = copies["planner"]
    for context in copies["contexts"]:
        summary = planner.summary_fields(context)
        # the plan at the start and the replan; not the other copy's replan
        assert summary["planner_solves"] == 2
        assert summary["last_landing_plan_t"] == pytest.approx(T_REPLAN)
