"""The LandingSupervisor LeafSystem in a Simulator: its ports, the 50 Hz update driving the
state machine, and the mission events it writes."""

import json

import numpy as np
from pydrake.systems.analysis import Simulator

from vioquad_drake.config.scenario import Scenario
from vioquad_drake.core.port_types import GRAVITY, MODES, PadEstimate, PlanStatus, VehicleStatus
from vioquad_drake.mission.landing_supervisor import LandingSupervisor
from vioquad_drake.mission.supervisor_logic import (SOURCE_NOT_READY, SOURCE_PRIMARY,
                                                    SupervisorConfig)


def make():
    s = Scenario()
    cfg = SupervisorConfig.from_configs(s.mission, s.planner, s.search, rest_height=0.1,
                                       camera_p_BC=[0, 0, -0.05])
    system = LandingSupervisor(cfg)
    simulator = Simulator(system)
    context = simulator.get_mutable_context()
    system.GetInputPort("state_estimate").FixValue(
        context, np.concatenate([[0, 0, 0.1], [0, 0, 0], [1, 0, 0, 0], [0, 0, 0]]))
    system.GetInputPort("pad_estimate").FixValue(context, PadEstimate())
    system.GetInputPort("plan_status").FixValue(context, PlanStatus())
    system.GetInputPort("vehicle_status").FixValue(context, VehicleStatus())
    system.GetInputPort("control").FixValue(context, np.array([GRAVITY, 0, 0, 0]))
    system.GetInputPort("source").FixValue(context, [SOURCE_NOT_READY])
    return system, simulator, context


def mode(system, context):
    return MODES[int(system.GetOutputPort("mode").Eval(context)[0])]


def test_initial_outputs():
    system, _, context = make()
    assert mode(system, context) == "idle"
    np.testing.assert_array_equal(system.GetOutputPort("vehicle_command").Eval(context),
                                  [0.0, 1.0, 0.0])
    assert system.GetOutputPort("request").Eval(context).seq == 0


def test_takes_off_once_the_estimator_is_ready_and_writes_its_events(tmp_path):
    system, simulator, context = make()
    simulator.AdvanceTo(2.0)
    assert mode(system, context) == "idle"                   # VIO not ready: stays on the ground
    system.GetInputPort("source").FixValue(context, [SOURCE_PRIMARY])
    simulator.AdvanceTo(2.05)
    assert mode(system, context) == "takeoff"
    assert system.GetOutputPort("vehicle_command").Eval(context)[0] == 1.0
    request = system.GetOutputPort("request").Eval(context)
    assert request.kind == "takeoff" and request.seq == 1
    assert request.target[2] == Scenario().mission.takeoff_height
    system.write_figures(context, {}, tmp_path)
    events = json.loads((tmp_path / "mission_events.json").read_text())
    assert [e["mode"] for e in events] == ["takeoff"] and 2.0 <= events[0]["t"] <= 2.05


def test_each_context_has_its_own_events(tmp_path):
    """The mode changes are in the Context: a copy taken on the ground and stepped on with
    the estimator still not ready has none, whatever the original did meanwhile."""
    system, simulator, context = make()
    simulator.AdvanceTo(2.0)
    grounded = context.Clone()
    system.GetInputPort("source").FixValue(context, [SOURCE_PRIMARY])
    simulator.AdvanceTo(2.05)
    Simulator(system, grounded).AdvanceTo(2.1)
    assert mode(system, grounded) == "idle"
    assert [m for _, m, _ in system.events(context)] == ["takeoff"]
    assert system.events(grounded) == ()
    system.write_figures(grounded, {}, tmp_path)
    assert json.loads((tmp_path / "mission_events.json").read_text()) == []
