"""Wiring of the search-and-land mission (Figure 1.1 and 4.2) into the scenario's diagram:

  estimator --primary_state--> StateSourceSwitch --state_estimate--> planner, controller,
  pad estimator, supervisor;  down camera --> LandingPadEstimator --pad_estimate--> planner,
  controller (PAMPC), supervisor, switch;  LandingSupervisor --request--> FovMinSnapPlanner
  --reference--> controller --control--> DescentOverride --> vehicle.
"""

from pydrake.systems.primitives import ConstantVectorSource

from vioquad_drake.mission.descent_override import DescentOverride
from vioquad_drake.core.port_types import GRAVITY
from vioquad_drake.mission.landing_supervisor import LandingSupervisor
from vioquad_drake.estimation.pad.landing_pad_estimator import LandingPadEstimator
from vioquad_drake.planning.fov_min_snap_planner import FovMinSnapPlanner
from vioquad_drake.config.loader import ScenarioError
from vioquad_drake.mission.state_source_switch import StateSourceSwitch
from vioquad_drake.mission.supervisor_logic import SupervisorConfig


def make_search_and_land(w):
    scenario, builder, vehicle = w.scenario, w.builder, w.vehicle
    for port in ("down_image", "down_image_time"):
        if not vehicle.HasOutputPort(port):
            raise ScenarioError("key 'sensors.down_camera_enabled': the search-and-land mission "
                                f"needs the vehicle's '{port}'")
    camera = w.down_camera
    vio = w.systems.get("vio")

    switch = builder.AddNamedSystem("state_source", StateSourceSwitch(
        camera.X_BC, rate_hz=scenario.sensors.imu.rate_hz, with_vio_status=vio is not None))
    builder.Connect(w.state_estimate, switch.GetInputPort("primary_state"))
    if vio is not None:
        builder.Connect(vio.GetOutputPort("vio_status"), switch.GetInputPort("vio_status"))
    if vehicle.HasOutputPort("imu"):
        builder.Connect(vehicle.GetOutputPort("imu"), switch.GetInputPort("imu"))
    elif vio is not None:
        raise ScenarioError("key 'sensors.imu.enabled': VIO needs the IMU")
    else:
        # Ground truth never fails, so the switch never dead-reckons: a resting IMU will do.
        rest = builder.AddNamedSystem("imu_at_rest", ConstantVectorSource([0, 0, GRAVITY, 0, 0, 0]))
        builder.Connect(rest.get_output_port(), switch.GetInputPort("imu"))
    state = switch.GetOutputPort("state_estimate")

    pad_estimator = builder.AddNamedSystem("pad_estimator", LandingPadEstimator.from_scenario(
        scenario, camera=camera))
    builder.Connect(vehicle.GetOutputPort("down_image"), pad_estimator.GetInputPort("down_image"))
    builder.Connect(vehicle.GetOutputPort("down_image_time"),
                    pad_estimator.GetInputPort("down_image_time"))
    builder.Connect(state, pad_estimator.GetInputPort("state_estimate"))
    pad = pad_estimator.GetOutputPort("pad_estimate")
    builder.Connect(pad, switch.GetInputPort("pad_estimate"))
    builder.Connect(pad_estimator.GetOutputPort("pad_relative"), switch.GetInputPort("pad_relative"))

    x0 = list(scenario.vehicle.initial_position[:2]) + [w.params.rest_height]
    planner = builder.AddNamedSystem("planner", FovMinSnapPlanner(
        scenario.planner, scenario.search, camera, w.params.rest_height, initial_position=x0))
    builder.Connect(state, planner.GetInputPort("state_estimate"))
    builder.Connect(pad, planner.GetInputPort("pad_estimate"))

    supervisor = builder.AddNamedSystem("supervisor", LandingSupervisor(
        SupervisorConfig.from_scenario(scenario, w.params.rest_height, camera.p_BC)))
    builder.Connect(state, supervisor.GetInputPort("state_estimate"))
    builder.Connect(pad, supervisor.GetInputPort("pad_estimate"))
    builder.Connect(planner.GetOutputPort("plan_status"), supervisor.GetInputPort("plan_status"))
    builder.Connect(vehicle.GetOutputPort("vehicle_status"),
                    supervisor.GetInputPort("vehicle_status"))
    builder.Connect(switch.GetOutputPort("source"), supervisor.GetInputPort("source"))
    builder.Connect(supervisor.GetOutputPort("request"), planner.GetInputPort("request"))

    w.state_estimate = state
    w.pad_estimate = pad
    w.reference = planner.GetOutputPort("reference")
    w.vehicle_command = supervisor.GetOutputPort("vehicle_command")
    w.mode = supervisor.GetOutputPort("mode")
    w.systems.update(planner=planner, supervisor=supervisor, pad_estimator=pad_estimator,
                     state_source=switch)

    def close_loop(w):
        pampc = scenario.controller.pampc
        override = builder.AddNamedSystem("descent_override", DescentOverride(
            scenario.mission.fallback_descent_speed, (pampc.tau_min, w.params.tau_max),
            [pampc.omega_xy_max, pampc.omega_xy_max, pampc.omega_z_max]))
        builder.Connect(w.control, override.GetInputPort("control"))
        builder.Connect(supervisor.GetOutputPort("mode"), override.GetInputPort("mode"))
        builder.Connect(state, override.GetInputPort("state_estimate"))
        w.control = override.GetOutputPort("control")
        builder.Connect(w.control, supervisor.GetInputPort("control"))
    return close_loop
