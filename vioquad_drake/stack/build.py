"""Builds the whole diagram of a scenario (Figure 1.1): vehicle, estimator, planner and
mission, controller, logs and Meshcat.

Components are chosen by the scenario through the factories below; each factory adds its
system to the builder and wires it to the ports in `Wiring`. A component that a scenario
asks for but that this build does not have is a ScenarioError, not a silent substitute.
"""

import dataclasses
from typing import Callable, Optional

from pydrake.systems.framework import DiagramBuilder

from vioquad_drake.core.camera_model import CameraModel
from vioquad_drake.outputs.flight_log import FlightLog, PadEstimateSampler, ReferenceSampler
from vioquad_drake.config.loader import ScenarioError


@dataclasses.dataclass
class Wiring:
    """The ports and handles that components connect to while the diagram is built."""
    builder: DiagramBuilder
    scenario: object
    vehicle: object = None
    params: object = None                 # VehicleParams
    down_camera: Optional[CameraModel] = None
    true_state: object = None             # output ports ...
    state_estimate: object = None
    reference: object = None
    control: object = None
    vehicle_command: object = None
    mode: object = None
    pad_estimate: object = None
    systems: dict = dataclasses.field(default_factory=dict)
    after_build: list = dataclasses.field(default_factory=list)   # f(w) once all are wired


def make_sim_vehicle(w: Wiring):
    from vioquad_drake.vehicle.sensors import add_sensors
    from vioquad_drake.vehicle.sim_vehicle import SimVehicle
    vehicle = w.builder.AddNamedSystem("vehicle", SimVehicle(w.scenario, add_sensors=add_sensors))
    w.vehicle, w.params = vehicle, vehicle.params
    w.true_state = vehicle.GetOutputPort("true_state")


def make_ground_truth_estimator(w: Wiring):
    if w.true_state is None:
        raise ScenarioError("key 'estimator.kind': 'ground_truth' needs a simulated vehicle")
    w.state_estimate = w.true_state


def make_geometric_controller(w: Wiring):
    from vioquad_drake.control.geometric_controller import GeometricController
    controller = w.builder.AddNamedSystem("controller", GeometricController(
        w.scenario.controller.geometric, w.params.tau_max))
    w.builder.Connect(w.state_estimate, controller.GetInputPort("state_estimate"))
    w.builder.Connect(w.reference, controller.GetInputPort("reference"))
    w.control = controller.GetOutputPort("control")
    w.systems["controller"] = controller


def make_pampc_controller(w: Wiring, perception: bool = True):
    """Pampc (4.20); perception=False is the plain MPC. The pad estimate is connected when
    a component before the controller (the mission or pad estimator) has provided it."""
    from vioquad_drake.control.pampc import Pampc
    controller = w.builder.AddNamedSystem("controller", Pampc(
        w.scenario.controller.pampc, w.params.tau_max, w.down_camera, perception=perception))
    w.builder.Connect(w.state_estimate, controller.GetInputPort("state_estimate"))
    w.builder.Connect(w.reference, controller.GetInputPort("reference"))
    if w.pad_estimate is not None:
        w.builder.Connect(w.pad_estimate, controller.GetInputPort("pad_estimate"))
    w.control = controller.GetOutputPort("control")
    w.systems["controller"] = controller


def make_scripted_mission(w: Wiring):
    from vioquad_drake.mission.scripted_mission import ScriptedMission
    mission = w.builder.AddNamedSystem("mission", ScriptedMission(w.scenario, w.params.rest_height))
    w.builder.Connect(w.state_estimate, mission.GetInputPort("state_estimate"))
    w.reference = mission.GetOutputPort("reference")
    w.vehicle_command = mission.GetOutputPort("vehicle_command")
    w.mode = mission.GetOutputPort("mode")
    w.systems["mission"] = mission

    def close_loop(w: Wiring):
        w.builder.Connect(w.control, mission.GetInputPort("control"))
    return close_loop


def make_mavlink_vehicle(w: Wiring):
    from vioquad_drake.hardware.hardware_vehicle import make_mavlink_vehicle as make
    make(w)


def make_fcu_estimator(w: Wiring):
    from vioquad_drake.hardware.hardware_vehicle import make_fcu_estimator as make
    make(w)


def make_vio_estimator(w: Wiring):
    """GtsamVio on the vehicle's IMU and stereo pair; W starts at the scenario's pose."""
    from vioquad_drake.estimation.vio.gtsam_vio import GtsamVio
    for port in ("imu", "stereo_left_image", "stereo_right_image"):
        if not w.vehicle.HasOutputPort(port):
            raise ScenarioError(f"key 'estimator.kind': 'vio' needs the vehicle's '{port}' "
                                "port (sensors.imu.enabled and sensors.stereo.enabled)")
    vio = w.builder.AddNamedSystem("vio", GtsamVio.from_scenario(
        w.scenario, getattr(w.params, "rest_height", 0.0)))
    for port in ("imu", "imu_time", "stereo_left_image", "stereo_right_image",
                 "stereo_left_image_time", "stereo_right_image_time"):
        if w.vehicle.HasOutputPort(port):
            w.builder.Connect(w.vehicle.GetOutputPort(port), vio.GetInputPort(port))
    w.state_estimate = vio.GetOutputPort("state_estimate")
    w.systems["vio"] = vio


VEHICLES: dict[str, Callable] = {"sim": make_sim_vehicle, "mavlink": make_mavlink_vehicle}
ESTIMATORS: dict[str, Callable] = {"ground_truth": make_ground_truth_estimator,
                                   "fcu": make_fcu_estimator}
CONTROLLERS: dict[str, Callable] = {"geometric": make_geometric_controller}
CONTROLLERS["pampc"] = make_pampc_controller
CONTROLLERS["mpc"] = lambda w: make_pampc_controller(w, perception=False)
ESTIMATORS["vio"] = make_vio_estimator
def make_search_and_land(w: Wiring):
    from vioquad_drake.stack.search_and_land import make_search_and_land as make
    return make(w)


MISSIONS: dict[str, Callable] = {"scripted": make_scripted_mission,
                                 "search_and_land": make_search_and_land}


def _pick(table: dict, key: str, value: str):
    if value not in table:
        raise ScenarioError(f"key '{key}': '{value}' is not available in this build "
                            f"(available: {sorted(table)})")
    return table[value]


@dataclasses.dataclass
class BuiltDiagram:
    """A built scenario diagram and the handles a run needs: its systems by role, the ports
    it logs by name, the log, the down camera's model and the Meshcat systems."""
    diagram: object
    systems: dict
    ports: dict
    log: FlightLog
    down_camera: Optional[CameraModel] = None
    overlay: object = None
    visualizer: object = None


def build_diagram(scenario, meshcat=None, extras=()) -> BuiltDiagram:
    """`extras`: more f(w) hooks run with `w.after_build` (e.g. the EuRoC recorder)."""
    builder = DiagramBuilder()
    w = Wiring(builder=builder, scenario=scenario)
    _pick(VEHICLES, "vehicle.kind", scenario.vehicle.kind)(w)
    w.down_camera = CameraModel.from_camera_config(scenario.sensors.down_camera)
    _pick(ESTIMATORS, "estimator.kind", scenario.estimator.kind)(w)
    close_mission = _pick(MISSIONS, "mission.kind", scenario.mission.kind)(w)
    _pick(CONTROLLERS, "controller.kind", scenario.controller.kind)(w)
    if close_mission is not None:
        close_mission(w)
    builder.Connect(w.control, w.vehicle.GetInputPort("control"))
    builder.Connect(w.vehicle_command, w.vehicle.GetInputPort("vehicle_command"))

    sampler = builder.AddNamedSystem("reference_sampler", ReferenceSampler())
    builder.Connect(w.reference, sampler.get_input_port())
    ports = {"control": w.control, "reference": sampler.get_output_port(), "mode": w.mode,
             "state_estimate": w.state_estimate}
    if w.true_state is not None:
        ports.update(true_state=w.true_state,
                     true_pad_state=w.vehicle.GetOutputPort("true_pad_state"),
                     gear_contact=w.vehicle.GetOutputPort("gear_contact"),
                     rotor_thrusts=w.vehicle.GetOutputPort("rotor_thrusts"))
    if w.pad_estimate is not None:
        pad_sampler = builder.AddNamedSystem("pad_estimate_sampler", PadEstimateSampler())
        builder.Connect(w.pad_estimate, pad_sampler.get_input_port())
        ports["pad_estimate"] = pad_sampler.get_output_port()
    vis = scenario.visualization
    log = FlightLog.add_to(builder, ports, 1.0 / vis.log_hz,
                           1.0 / scenario.sensors.down_camera.fps, w.true_state)

    overlay = visualizer = None
    if meshcat is not None:
        from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams, Role
        from vioquad_drake.outputs.meshcat_overlay import MeshcatOverlay
        params = MeshcatVisualizerParams(publish_period=1.0 / vis.publish_hz,
                                         role=Role.kIllustration, prefix="visual")
        visualizer = MeshcatVisualizer.AddToBuilder(
            builder, w.vehicle.GetOutputPort("query_object"), meshcat, params)
        with_estimate = scenario.estimator.kind != "ground_truth"
        controller = w.systems.get("controller")
        horizon = (controller.GetOutputPort("horizon")
                   if controller is not None and controller.HasOutputPort("horizon") else None)
        overlay = builder.AddNamedSystem("overlay", MeshcatOverlay(
            meshcat, 1.0 / vis.trail_hz, with_estimate=with_estimate, with_mode=True,
            with_pad_estimate=w.pad_estimate is not None,
            horizon_size=horizon.size() // 3 if horizon is not None else 0,
            pad_size=scenario.pad.size))
        builder.Connect(w.mode, overlay.GetInputPort("mode"))
        if w.pad_estimate is not None:
            builder.Connect(w.pad_estimate, overlay.GetInputPort("pad_estimate"))
        if horizon is not None:
            builder.Connect(horizon, overlay.GetInputPort("horizon"))
        builder.Connect(w.true_state if w.true_state is not None else w.state_estimate,
                        overlay.GetInputPort("true_state"))
        builder.Connect(w.reference, overlay.GetInputPort("reference"))
        if with_estimate:
            builder.Connect(w.state_estimate, overlay.GetInputPort("state_estimate"))
        from vioquad_drake.outputs.camera_frustum import add_camera_frustum
        add_camera_frustum(builder, meshcat, w.vehicle, w.down_camera)
    for hook in list(w.after_build) + list(extras):
        hook(w)
    diagram = builder.Build()
    diagram.set_name(f"vioquad_{scenario.name}")
    systems = dict(w.systems, vehicle=w.vehicle)
    ports = dict(ports, mode=w.mode, reference=w.reference)
    return BuiltDiagram(diagram=diagram, systems=systems, ports=ports, log=log,
                        down_camera=w.down_camera, overlay=overlay, visualizer=visualizer)
