"""The two missions of a scenario, each added by one function that returns its ports:

- `add_scripted_mission`: take off, hover, land in place or on the known pad (no perception);
- `add_search_and_land` (Figures 1.1 and 4.2):

  estimator --primary_state--> StateSourceSwitch --state_estimate--> planner, controller,
  pad estimator, supervisor;  IMU, baro, rangefinder --> FallbackEstimator --fallback_attitude,
  fallback_vertical--> StateSourceSwitch (what it falls back on, independent of the VIO);  down camera --> LandingPadEstimator --pad_estimate--> planner,
  controller (PAMPC), supervisor, switch;  LandingSupervisor --request--> FovMinSnapPlanner
  --reference--> controller --control--> DescentOverride (`add_descent_override`) --> vehicle.

The mission needs the controller's command (touchdown is read from the commanded thrust): its
`control_input` is connected by the assembly once the controller exists.
"""

import dataclasses
from typing import Optional

from pydrake.systems.framework import InputPort, OutputPort
from pydrake.systems.primitives import ConstantVectorSource

from vioquad_drake.config.loader import ScenarioError
from vioquad_drake.core.port_types import GRAVITY


@dataclasses.dataclass(frozen=True)
class MissionPorts:
    state_estimate: OutputPort             # the estimate the mission and controller fly on
    reference: OutputPort
    vehicle_command: OutputPort
    mode: OutputPort
    control_input: InputPort               # the command actually sent to the vehicle
    pad_estimate: Optional[OutputPort] = None
    supervisor: object = None              # LandingSupervisor (search and land only)
    systems: dict = dataclasses.field(default_factory=dict)


def add_scripted_mission(builder, mission, planner, pad, params, state_estimate) -> MissionPorts:
    from vioquad_drake.mission.scripted_mission import ScriptedMission
    system = builder.AddNamedSystem("mission", ScriptedMission(mission, planner, pad,
                                                               params.rest_height))
    builder.Connect(state_estimate, system.GetInputPort("state_estimate"))
    return MissionPorts(state_estimate=state_estimate,
                        reference=system.GetOutputPort("reference"),
                        vehicle_command=system.GetOutputPort("vehicle_command"),
                        mode=system.GetOutputPort("mode"),
                        control_input=system.GetInputPort("control"),
                        systems={"mission": system})


def add_search_and_land(builder, mission, planner, search, pad, pad_estimator_config,
                        imu_config, vehicle_config, vehicle, estimate, camera,
                        diagnostics=None, envelope=None) -> MissionPorts:
    """`vehicle`: the assembly's VehiclePorts; `estimate`: its EstimatorPorts; `camera`: the
    down camera's CameraModel; `envelope`: the controller's FlightEnvelope, which the planner's
    plans keep."""
    from vioquad_drake.estimation.pad.landing_pad_estimator import LandingPadEstimator
    from vioquad_drake.mission.landing_supervisor import LandingSupervisor
    from vioquad_drake.mission.state_source_switch import StateSourceSwitch
    from vioquad_drake.mission.supervisor_logic import SupervisorConfig
    from vioquad_drake.planning.fov_min_snap_planner import FovMinSnapPlanner
    measured = vehicle.port("down_tag_corners") is not None     # sensors.model measurement
    frame = "down_tag_corners" if measured else "down_image"
    for name in (frame, "down_image_time"):
        if vehicle.port(name) is None:
            raise ScenarioError("key 'sensors.down_camera_enabled': the search-and-land mission "
                                f"needs the vehicle's '{name}'")
    vio = estimate.vio
    rest_height = vehicle.params.rest_height

    fallback = None
    if vehicle.port("imu") is not None:
        # Attitude and height from the raw IMU, baro and rangefinder, never from the VIO.
        from vioquad_drake.estimation.fallback.fallback_estimator import FallbackEstimator
        p0 = vehicle_config.initial_position
        fallback = builder.AddNamedSystem("fallback_estimator", FallbackEstimator(
            rate_hz=imu_config.rate_hz, initial_yaw=vehicle_config.initial_yaw,
            initial_height=p0[2] if len(p0) == 3 else rest_height,
            with_barometer=vehicle.port("barometer") is not None,
            with_rangefinder=vehicle.port("rangefinder") is not None))
        for name in ("imu", "barometer", "rangefinder"):
            if vehicle.port(name) is not None:
                builder.Connect(vehicle.port(name), fallback.GetInputPort(name))
    switch = builder.AddNamedSystem("state_source", StateSourceSwitch(
        camera.X_BC, rate_hz=imu_config.rate_hz, with_vio_status=vio is not None,
        with_fallback=fallback is not None))
    builder.Connect(estimate.state_estimate, switch.GetInputPort("primary_state"))
    if fallback is not None:
        builder.Connect(fallback.GetOutputPort("attitude"), switch.GetInputPort("fallback_attitude"))
        builder.Connect(fallback.GetOutputPort("vertical"), switch.GetInputPort("fallback_vertical"))
    if vio is not None:
        builder.Connect(vio.GetOutputPort("vio_status"), switch.GetInputPort("vio_status"))
    if vehicle.port("imu") is not None:
        builder.Connect(vehicle.port("imu"), switch.GetInputPort("imu"))
    elif vio is not None:
        raise ScenarioError("key 'sensors.imu.enabled': VIO needs the IMU")
    else:
        # Ground truth never fails, so the switch never dead-reckons: a resting IMU will do.
        rest = builder.AddNamedSystem("imu_at_rest", ConstantVectorSource([0, 0, GRAVITY, 0, 0, 0]))
        builder.Connect(rest.get_output_port(), switch.GetInputPort("imu"))
    state = switch.GetOutputPort("state_estimate")

    pad_estimator = builder.AddNamedSystem("pad_estimator", LandingPadEstimator.from_configs(
        pad_estimator_config, pad, camera, measurement=measured))
    builder.Connect(vehicle.port(frame), pad_estimator.GetInputPort(frame))
    builder.Connect(vehicle.port("down_image_time"), pad_estimator.GetInputPort("down_image_time"))
    builder.Connect(state, pad_estimator.GetInputPort("state_estimate"))
    pad_estimate = pad_estimator.GetOutputPort("pad_estimate")
    builder.Connect(pad_estimate, switch.GetInputPort("pad_estimate"))
    builder.Connect(pad_estimator.GetOutputPort("pad_relative"), switch.GetInputPort("pad_relative"))

    x0 = list(vehicle_config.initial_position[:2]) + [rest_height]
    from vioquad_drake.core.pad_layout import load_pad_layout
    from vioquad_drake.core.paths import resolve
    from vioquad_drake.planning.flyability import layout_symmetry
    symmetry = layout_symmetry(load_pad_layout(resolve(pad.layout), pad_size=pad.size).tags)
    planner_system = builder.AddNamedSystem("planner", FovMinSnapPlanner(
        planner, search, camera, rest_height, initial_position=x0, diagnostics=diagnostics,
        envelope=envelope, heading_symmetry=symmetry))
    builder.Connect(state, planner_system.GetInputPort("state_estimate"))
    builder.Connect(pad_estimate, planner_system.GetInputPort("pad_estimate"))

    supervisor = builder.AddNamedSystem("supervisor", LandingSupervisor(
        SupervisorConfig.from_configs(mission, planner, search, rest_height, camera.p_BC,
                                      autopilot_land=vehicle_config.kind == "mavlink")))
    builder.Connect(state, supervisor.GetInputPort("state_estimate"))
    builder.Connect(pad_estimate, supervisor.GetInputPort("pad_estimate"))
    builder.Connect(planner_system.GetOutputPort("plan_status"),
                    supervisor.GetInputPort("plan_status"))
    builder.Connect(vehicle.port("vehicle_status"), supervisor.GetInputPort("vehicle_status"))
    builder.Connect(switch.GetOutputPort("source"), supervisor.GetInputPort("source"))
    builder.Connect(supervisor.GetOutputPort("request"), planner_system.GetInputPort("request"))
    systems = {"planner": planner_system, "supervisor": supervisor,
               "pad_estimator": pad_estimator, "state_source": switch}
    if fallback is not None:
        systems["fallback_estimator"] = fallback
    return MissionPorts(
        state_estimate=state, reference=planner_system.GetOutputPort("reference"),
        vehicle_command=supervisor.GetOutputPort("vehicle_command"),
        mode=supervisor.GetOutputPort("mode"), control_input=supervisor.GetInputPort("control"),
        pad_estimate=pad_estimate, supervisor=supervisor, systems=systems)


def add_descent_override(builder, mission, pampc, params, control, mode, state_estimate,
                         source=None, imu=None, vehicle_config=None, imu_rate_hz=200.0,
                         fallback=None):
    """The blind descent of the fallback between the controller and the vehicle (within the
    PAMPC's thrust and rate bounds; `source`: the state-source switch's, so that it damps the
    pad-relative velocity; `imu` and `vehicle_config`: the rotor drag's airspeed, damped
    without the pad; `fallback`: the FallbackEstimator the descent flies on); returns the
    command actually sent."""
    from vioquad_drake.mission.descent_override import DescentOverride, drag_per_mass
    mu = None
    if imu is not None and vehicle_config is not None:
        mu = drag_per_mass(params.mass, vehicle_config.rotors.thrust_coefficient,
                           vehicle_config.aero.rotor_drag_coefficient)
    override = builder.AddNamedSystem("descent_override", DescentOverride(
        mission.fallback_descent_speed, (pampc.tau_min, params.tau_max),
        [pampc.omega_xy_max, pampc.omega_xy_max, pampc.omega_z_max], mu=mu,
        rate_hz=imu_rate_hz))
    builder.Connect(control, override.GetInputPort("control"))
    builder.Connect(mode, override.GetInputPort("mode"))
    builder.Connect(state_estimate, override.GetInputPort("state_estimate"))
    if source is not None:
        builder.Connect(source, override.GetInputPort("source"))
    if mu is not None:
        builder.Connect(imu, override.GetInputPort("imu"))
    if fallback is not None:
        builder.Connect(fallback.GetOutputPort("attitude"),
                        override.GetInputPort("fallback_attitude"))
        builder.Connect(fallback.GetOutputPort("vertical"),
                        override.GetInputPort("fallback_vertical"))
    return override.GetOutputPort("control")
