"""Shared set-up for the PAMPC tests: the default landing plan and closed loops on the rate
model (2.1) as a Drake diagram."""

import dataclasses
import functools

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (Adder, ConstantValueSource, ConstantVectorSource,
                                        LogVectorOutput, MatrixGain)

from vioquad_drake.config.scenario import Scenario
from vioquad_drake.core.camera_model import CameraModel
from vioquad_drake.core.port_types import PadEstimate
from vioquad_drake.core.rotations import yaw_to_quat
from vioquad_drake.planning.landing_planner import plan_landing
from vioquad_drake.vehicle.quadrotor_rate_model import QuadrotorRateModel
from vioquad_drake.vehicle.world import pad_pose

SCENARIO = Scenario()
CAMERA = CameraModel.from_camera_config(SCENARIO.sensors.down_camera)
PAD_POSITION = np.array(SCENARIO.pad.position, dtype=float)     # (4, 4, 0)
PAD_YAW = float(SCENARIO.pad.yaw)                                 # 1.2 rad
# The iris of DECISIONS.md: 4 rotors x 7.0 N / 1.5 kg; h_r = 0.10 m from the gear geometry.
TAU_MAX = 4 * SCENARIO.vehicle.rotors.max_thrust / 1.5
REST_HEIGHT = 0.10
# The tests' default landing start: 1.5 m above the pad and 0.5 m off it, hovering, yaw 0.
LANDING_START = PAD_POSITION + np.array([-0.4, -0.3, 1.5])


def pampc_config(**overrides):
    return dataclasses.replace(SCENARIO.controller.pampc, **overrides)


@functools.lru_cache(maxsize=8)
def _planned(start: tuple, v0: tuple, yaw0: float):
    plan = plan_landing(0.0, np.array(start), np.array(v0), np.zeros(3), yaw0, PAD_POSITION,
                        PAD_YAW, np.zeros(3), SCENARIO.planner, CAMERA, REST_HEIGHT)
    if not plan.success:
        raise RuntimeError(f"the planner gave no landing plan: {plan.message}")
    return plan.reference


def default_landing_reference(start=LANDING_START, v0=(0.0, 0.0, 0.0), yaw0=0.0):
    """The planner's landing plan (default settings, FOV constraints on) from `start`
    (hovering unless v0) to the landing end above the pad, starting at t = 0."""
    return _planned(tuple(np.asarray(start, dtype=float)), tuple(v0), float(yaw0))


def pad_estimate(t_last=0.0) -> PadEstimate:
    return PadEstimate(X_WA=pad_pose(SCENARIO.pad), v_W=np.zeros(3), t_last=t_last,
                       visible=True, valid=True)


def model_state(position, yaw=0.0, velocity=(0.0, 0.0, 0.0)) -> np.ndarray:
    return np.concatenate([position, velocity, yaw_to_quat(yaw)])


def fly_rate_model(controller, reference, x0, duration, pad=None, control_bias=None,
                   log_period=0.01):
    """Closes `controller` (a Pampc or GeometricController) around QuadrotorRateModel.

    Returns (times, states (n, 10), controls (n, 4)); `control_bias` (4) is added to the
    command before the model, a persistent actuation disturbance."""
    builder = DiagramBuilder()
    model = builder.AddSystem(QuadrotorRateModel(initial_state=x0))
    builder.AddSystem(controller)
    # The 13-state estimate from the 10-state model (the rates are not part of it).
    to_estimate = builder.AddSystem(MatrixGain(np.vstack([np.eye(10), np.zeros((3, 10))])))
    builder.Connect(model.get_output_port(), to_estimate.get_input_port())
    builder.Connect(to_estimate.get_output_port(), controller.GetInputPort("state_estimate"))
    ref = builder.AddSystem(ConstantValueSource(AbstractValue.Make(reference)))
    builder.Connect(ref.get_output_port(), controller.GetInputPort("reference"))
    if pad is not None:
        pad_source = builder.AddSystem(ConstantValueSource(AbstractValue.Make(pad)))
        builder.Connect(pad_source.get_output_port(), controller.GetInputPort("pad_estimate"))
    command = controller.GetOutputPort("control")
    if control_bias is not None:
        adder = builder.AddSystem(Adder(2, 4))
        bias = builder.AddSystem(ConstantVectorSource(np.asarray(control_bias, dtype=float)))
        builder.Connect(command, adder.get_input_port(0))
        builder.Connect(bias.get_output_port(), adder.get_input_port(1))
        command = adder.get_output_port()
    builder.Connect(command, model.get_input_port())
    state_log = LogVectorOutput(model.get_output_port(), builder, log_period)
    control_log = LogVectorOutput(controller.GetOutputPort("control"), builder, log_period)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(duration)
    context = simulator.get_context()
    states = state_log.FindLog(context)
    controls = control_log.FindLog(context)
    return states.sample_times(), states.data().T, controls.data().T


def pixel_distances(states, pad_position=PAD_POSITION) -> np.ndarray:
    """Distance (px) of the pad centre's projection to the principal point along a path."""
    from vioquad_drake.core.rotations import quat_to_rotation
    q = states[:, 6:10] / np.linalg.norm(states[:, 6:10], axis=1, keepdims=True)
    uv, depth = CAMERA.project_many(pad_position, states[:, 0:3], quat_to_rotation(q))
    return CAMERA.pixel_distance_to_principal_point(uv)


def fly_sim_vehicle(make_controller, reference, start, yaw=0.0, scenario=SCENARIO, pad=None,
                    log_period=0.01):
    """Closes a controller around SimVehicle (rigid body, motors, rate loop), started
    hovering at `start`. `make_controller(params)` gets the VehicleParams.

    Returns (times, true states (n, 13), controls (n, 4), controller)."""
    from vioquad_drake.vehicle.sim_vehicle import SimVehicle
    builder = DiagramBuilder()
    vehicle = builder.AddSystem(SimVehicle(scenario.vehicle, scenario.world, scenario.pad))
    controller = builder.AddSystem(make_controller(vehicle.params))
    builder.Connect(vehicle.GetOutputPort("true_state"), controller.GetInputPort("state_estimate"))
    ref = builder.AddSystem(ConstantValueSource(AbstractValue.Make(reference)))
    builder.Connect(ref.get_output_port(), controller.GetInputPort("reference"))
    if pad is not None:
        pad_source = builder.AddSystem(ConstantValueSource(AbstractValue.Make(pad)))
        builder.Connect(pad_source.get_output_port(), controller.GetInputPort("pad_estimate"))
    builder.Connect(controller.GetOutputPort("control"), vehicle.GetInputPort("control"))
    armed = builder.AddSystem(ConstantVectorSource([1.0, 1.0, 0.0]))
    builder.Connect(armed.get_output_port(), vehicle.GetInputPort("vehicle_command"))
    state_log = LogVectorOutput(vehicle.GetOutputPort("true_state"), builder, log_period)
    control_log = LogVectorOutput(controller.GetOutputPort("control"), builder, log_period)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    vehicle_context = vehicle.GetMyMutableContextFromRoot(context)
    vehicle.set_body_state(vehicle_context, np.asarray(start, dtype=float), yaw=yaw)
    vehicle.set_rotor_thrusts(vehicle_context, np.full(4, vehicle.params.hover_rotor_thrust))
    simulator.AdvanceTo(reference.t_end)
    states = state_log.FindLog(context)
    controls = control_log.FindLog(context)
    return states.sample_times(), states.data().T, controls.data().T, controller
