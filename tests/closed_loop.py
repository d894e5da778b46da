"""A small closed loop for tests: SimVehicle + a controller tracking a fixed Reference."""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantValueSource, ConstantVectorSource, LogVectorOutput

from vioquad_drake.config.scenario import Scenario
from vioquad_drake.vehicle.sim_vehicle import SimVehicle


def open_loop_vehicle(scenario, control=(0.0, 0.0, 0.0, 0.0), command=(0.0, 0.0, 0.0)):
    """SimVehicle with the scenario's sensors and faults, its `control` and `vehicle_command`
    held at the given values; returns (vehicle, simulator)."""
    builder = DiagramBuilder()
    vehicle = builder.AddNamedSystem("vehicle", SimVehicle(
        scenario.vehicle, scenario.world, scenario.pad, sensors=scenario.sensors,
        faults=scenario.faults, seed=scenario.seed))
    for name in ("control", "vehicle_command"):
        builder.ExportInput(vehicle.GetInputPort(name), name)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    diagram.GetInputPort("control").FixValue(context, list(control))
    diagram.GetInputPort("vehicle_command").FixValue(context, list(command))
    return vehicle, simulator


def fly_reference(reference, make_controller, t_end, scenario=None, start_state=None,
                  log_period=0.01):
    """Fly `reference` from its initial state; returns (times, true states (n, 13), vehicle).

    `make_controller(vehicle) -> system` with inputs `state_estimate`, `reference` and output
    `control`.
    """
    scenario = scenario or Scenario()
    builder = DiagramBuilder()
    vehicle = builder.AddSystem(SimVehicle(scenario.vehicle, scenario.world, scenario.pad,
                                           seed=scenario.seed))
    controller = builder.AddSystem(make_controller(vehicle))
    ref = builder.AddSystem(ConstantValueSource(AbstractValue.Make(reference)))
    arm = builder.AddSystem(ConstantVectorSource([1.0, 1.0, 0.0]))
    builder.Connect(ref.get_output_port(), controller.GetInputPort("reference"))
    builder.Connect(vehicle.GetOutputPort("true_state"), controller.GetInputPort("state_estimate"))
    builder.Connect(controller.GetOutputPort("control"), vehicle.GetInputPort("control"))
    builder.Connect(arm.get_output_port(), vehicle.GetInputPort("vehicle_command"))
    log = LogVectorOutput(vehicle.GetOutputPort("true_state"), builder, log_period)
    simulator = Simulator(builder.Build())
    context = vehicle.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    if start_state is None:
        x0, _ = reference.sample(reference.t0)
        from vioquad_drake.core.rotations import quat_to_yaw
        start_state = dict(position=x0[0:3], velocity=x0[3:6], yaw=quat_to_yaw(x0[6:10]))
    vehicle.set_body_state(context, **start_state)
    vehicle.set_rotor_thrusts(context, np.full(4, vehicle.params.hover_rotor_thrust))
    simulator.AdvanceTo(t_end)
    data = log.FindLog(simulator.get_context())
    return data.sample_times(), data.data().T, vehicle
