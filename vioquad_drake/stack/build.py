"""The whole diagram of a scenario (Figure 1.1), assembled in one sequence:

    vehicle   = add_vehicle(...)            SimVehicle, or HardwareVehicle over a MAVLink link
    estimate  = add_state_estimator(...)    ground truth, GtsamVio or the autopilot's estimate
    mission   = add_scripted_mission(...)   or add_search_and_land(...) (stack/missions.py)
    control   = add_controller(...)         geometric, MPC or PAMPC
    control   = add_descent_override(...)   the search-and-land mission's blind descent
    connect the loop; add_flight_log(...); add_meshcat(...); add_euroc_recorder(...);
    add_mcap_log(...); add_replay_view(...) (outputs/replay_view.py)

Each `add_*` takes the config sections it needs and returns the ports it provides (a small
frozen dataclass); nothing is mutated after it returns. The order of the calls is the order the
systems are added, which fixes their indices (Drake draws the random context in that order).
"""

import dataclasses
from typing import Optional

from pydrake.systems.framework import DiagramBuilder, OutputPort

from vioquad_drake.config.loader import ScenarioError
from vioquad_drake.config.planner_config import flight_envelope
from vioquad_drake.core.camera_model import CameraModel
from vioquad_drake.core.diagnostics import RunDiagnostics
from vioquad_drake.core.sample_times import sample_period
from vioquad_drake.outputs.flight_log import FlightLog, PadEstimateSampler, ReferenceSampler
from vioquad_drake.stack.missions import (MissionPorts, add_descent_override,
                                          add_scripted_mission, add_search_and_land)


@dataclasses.dataclass(frozen=True)
class VehiclePorts:
    system: object                         # SimVehicle or HardwareVehicle
    params: object                         # VehicleParams
    true_state: OutputPort
    mavlink: object = None                 # the MavlinkVehicle inside a HardwareVehicle

    def port(self, name: str) -> Optional[OutputPort]:
        return self.system.GetOutputPort(name) if self.system.HasOutputPort(name) else None


@dataclasses.dataclass(frozen=True)
class EstimatorPorts:
    state_estimate: OutputPort
    vio: object = None                     # GtsamVio, when the estimate is the VIO's


def start_position(vehicle_config, rest_height: float) -> list:
    """The vehicle's start in W: x, y of the scenario and z at rest on the gear (or given)."""
    p = vehicle_config.initial_position
    return [p[0], p[1], p[2] if len(p) == 3 else rest_height]


def add_vehicle(builder, scenario, link=None, diagnostics=None) -> VehiclePorts:
    """`vehicle.kind` sim: SimVehicle with the scenario's sensors and faults; mavlink: the
    autopilot over `link` (opened by `vioquad fly`; without one this is refused)."""
    s = scenario
    if s.vehicle.kind == "sim":
        from vioquad_drake.vehicle.sim_vehicle import SimVehicle
        vehicle = builder.AddNamedSystem("vehicle", SimVehicle(
            s.vehicle, s.world, s.pad, sensors=s.sensors, faults=s.faults, seed=s.seed))
        return VehiclePorts(vehicle, vehicle.params, vehicle.GetOutputPort("true_state"))
    if s.sensors.model == "measurement" and not s.vehicle.mavlink.sitl:
        raise ScenarioError("key 'sensors.model': 'measurement' replaces the simulated cameras "
                            "and needs vehicle.kind 'sim' or a SITL peer "
                            "(vehicle.mavlink.sitl)")
    if link is None:
        raise ScenarioError("key 'vehicle.kind': 'mavlink' talks to a flight controller and "
                            "runs only under `vioquad fly`; use kind 'sim' for `vioquad sim`")
    from vioquad_drake.hardware.hardware_vehicle import HardwareVehicle
    vehicle = builder.AddNamedSystem("vehicle", HardwareVehicle(
        s.vehicle, s.world, s.pad, s.sensors, link, faults=s.faults, seed=s.seed,
        diagnostics=diagnostics))
    return VehiclePorts(vehicle, vehicle.params, vehicle.GetOutputPort("true_state"),
                        mavlink=vehicle.core)


def add_state_estimator(builder, estimator, sensors, vehicle_config,
                        vehicle: VehiclePorts) -> EstimatorPorts:
    """`estimator.kind`: ground_truth (a simulated vehicle's true state), vio (GtsamVio on the
    IMU and the stereo pair, W at the start pose) or fcu (PX4's own estimate)."""
    if estimator.kind == "ground_truth":      # over MAVLink: the SITL peer's truth
        return EstimatorPorts(vehicle.true_state)
    if estimator.kind == "fcu":
        if vehicle.port("fcu_state") is None:
            raise ScenarioError("key 'estimator.kind': 'fcu' needs vehicle.kind 'mavlink'")
        return EstimatorPorts(vehicle.port("fcu_state"))
    from vioquad_drake.estimation.vio.gtsam_vio import GtsamVio
    measured = sensors.model == "measurement"
    images = ("stereo_features",) if measured else ("stereo_left_image", "stereo_right_image")
    for name in ("imu",) + images:
        if vehicle.port(name) is None:
            raise ScenarioError(f"key 'estimator.kind': 'vio' needs the vehicle's '{name}' "
                                "port (sensors.imu.enabled and sensors.stereo.enabled)")
    # On hardware the pair as calibrated (the camchain's baseline and mount) builds the rig.
    stereo = getattr(vehicle.system, "calibrated_stereo", None) or sensors.stereo
    vio = builder.AddNamedSystem("vio", GtsamVio.from_configs(
        estimator.vio, stereo, sensors.imu,
        start_position(vehicle_config, vehicle.params.rest_height), vehicle_config.initial_yaw,
        measurement=measured))
    for name in ("imu", "imu_time") + images + ("stereo_left_image_time",
                                                 "stereo_right_image_time"):
        if vehicle.port(name) is not None:
            builder.Connect(vehicle.port(name), vio.GetInputPort(name))
    return EstimatorPorts(vio.GetOutputPort("state_estimate"), vio=vio)


def add_controller(builder, controller, params, camera: CameraModel, state_estimate,
                   reference, pad_estimate=None, diagnostics=None):
    """`controller.kind`: geometric (the take-off baseline), pampc (4.20) or mpc (PAMPC without
    the perception cost); returns (system, its `control` port)."""
    if controller.kind == "geometric":
        from vioquad_drake.control.geometric_controller import GeometricController
        system = builder.AddNamedSystem("controller", GeometricController(
            controller.geometric, params.tau_max, diagnostics=diagnostics))
    else:
        from vioquad_drake.control.pampc import Pampc
        system = builder.AddNamedSystem("controller", Pampc(
            controller.pampc, params.tau_max, camera, perception=controller.kind == "pampc",
            diagnostics=diagnostics))
        if pad_estimate is not None:
            builder.Connect(pad_estimate, system.GetInputPort("pad_estimate"))
    builder.Connect(state_estimate, system.GetInputPort("state_estimate"))
    builder.Connect(reference, system.GetInputPort("reference"))
    return system, system.GetOutputPort("control")


def add_flight_log(builder, visualization, frame_fps: float, vehicle: VehiclePorts,
                   mission: MissionPorts, control, estimate: EstimatorPorts = None):
    """The logged signals of log.npz: control, reference, mode, estimate; the truth when there
    is one; the pad estimate when a mission estimates the pad; with a VIO its own estimate
    (`vio_estimate`: what the mission flew on is `state_estimate`, which the fallback replaces)
    and `vio_health`; the state source when there is a switch. Returns (FlightLog, the sampled
    reference port, which the MCAP log shares)."""
    sampler = builder.AddNamedSystem("reference_sampler", ReferenceSampler())
    builder.Connect(mission.reference, sampler.get_input_port())
    ports = {"control": control, "reference": sampler.get_output_port(), "mode": mission.mode,
             "state_estimate": mission.state_estimate,
             "true_state": vehicle.true_state,
             "true_pad_state": vehicle.port("true_pad_state"),
             "gear_contact": vehicle.port("gear_contact"),
             "rotor_thrusts": vehicle.port("rotor_thrusts")}
    if estimate is not None and estimate.vio is not None:
        ports["vio_estimate"] = estimate.vio.GetOutputPort("state_estimate")
        ports["vio_health"] = estimate.vio.GetOutputPort("vio_health")
    if "state_source" in mission.systems:
        ports["state_source"] = mission.systems["state_source"].GetOutputPort("source")
    if "fallback_estimator" in mission.systems:
        fallback = mission.systems["fallback_estimator"]
        ports["fallback_attitude"] = fallback.GetOutputPort("attitude")
        ports["fallback_vertical"] = fallback.GetOutputPort("vertical")
    if mission.pad_estimate is not None:
        pad_sampler = builder.AddNamedSystem("pad_estimate_sampler", PadEstimateSampler())
        builder.Connect(mission.pad_estimate, pad_sampler.get_input_port())
        ports["pad_estimate"] = pad_sampler.get_output_port()
    log = FlightLog.add_to(builder, ports, 1.0 / visualization.log_hz, sample_period(frame_fps),
                           vehicle.true_state)
    return log, sampler.get_output_port()


def add_meshcat(builder, meshcat, visualization, pad_size: float, with_estimate: bool,
                vehicle: VehiclePorts, mission: MissionPorts, camera: CameraModel,
                controller=None):
    """Meshcat: the plant's illustration geometry, the overlay (trails, references, pad
    estimate, MPC horizon) and the down camera's frustum; returns (visualizer, overlay)."""
    from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams, Role

    from vioquad_drake.outputs.camera_frustum import add_camera_frustum
    from vioquad_drake.outputs.meshcat_overlay import MeshcatOverlay
    params = MeshcatVisualizerParams(publish_period=1.0 / visualization.publish_hz,
                                     role=Role.kIllustration, prefix="visual")
    visualizer = MeshcatVisualizer.AddToBuilder(builder, vehicle.port("query_object"), meshcat,
                                                params)
    horizon = (controller.GetOutputPort("horizon")
               if controller is not None and controller.HasOutputPort("horizon") else None)
    overlay = builder.AddNamedSystem("overlay", MeshcatOverlay(
        meshcat, 1.0 / visualization.trail_hz, with_estimate=with_estimate, with_mode=True,
        with_pad_estimate=mission.pad_estimate is not None,
        horizon_size=horizon.size() // 3 if horizon is not None else 0, pad_size=pad_size))
    builder.Connect(mission.mode, overlay.GetInputPort("mode"))
    if mission.pad_estimate is not None:
        builder.Connect(mission.pad_estimate, overlay.GetInputPort("pad_estimate"))
    if horizon is not None:
        builder.Connect(horizon, overlay.GetInputPort("horizon"))
    builder.Connect(vehicle.true_state, overlay.GetInputPort("true_state"))
    builder.Connect(mission.reference, overlay.GetInputPort("reference"))
    if with_estimate:
        builder.Connect(mission.state_estimate, overlay.GetInputPort("state_estimate"))
    add_camera_frustum(builder, meshcat, vehicle.system, camera)
    return visualizer, overlay


def add_mcap_log(builder, path, visualization, pad_size: float, with_estimate: bool,
                 vehicle: VehiclePorts, mission: MissionPorts, control,
                 estimate: EstimatorPorts, reference_sample, controller=None):
    """The MCAP log of the run (outputs/mcap_log.py) on whatever of these the diagram has:
    truth, estimate, control, reference, mode, the cameras, the pad estimator's estimate and
    tags, the planner's plan status, the VIO's status and the MPC's horizon."""
    from vioquad_drake.outputs.mcap_log import REQUIRED, McapLog
    pad_estimator = mission.systems.get("pad_estimator")
    planner = mission.systems.get("planner")
    horizon = (controller.GetOutputPort("horizon")
               if controller is not None and controller.HasOutputPort("horizon") else None)
    ports = {"true_state": vehicle.true_state, "true_pad_state": vehicle.port("true_pad_state"),
             "control": control, "mode": mission.mode, "reference": mission.reference,
             # the reference at the current time, as add_flight_log samples it for log.npz
             "reference_sample": reference_sample,
             "rotor_thrusts": vehicle.port("rotor_thrusts"),
             "gear_contact": vehicle.port("gear_contact"),
             "state_estimate": mission.state_estimate if with_estimate else None,
             "pad_estimate": mission.pad_estimate,
             "tag_detections": pad_estimator.GetOutputPort("tag_detections")
             if pad_estimator is not None else None,
             "plan_status": planner.GetOutputPort("plan_status") if planner is not None else None,
             "vio_status": estimate.vio.GetOutputPort("vio_status")
             if estimate.vio is not None else None}
    ports = {name: port for name, port in ports.items() if port is not None}
    cameras = {prefix: model for prefix, model in getattr(vehicle.system, "camera_models",
                                                          {}).items()
               if vehicle.port(f"{prefix}_image") is not None}
    pad_ids = ([tag.id for tag in pad_estimator.tracker.layout.tags]
               if pad_estimator is not None else [])
    log = builder.AddNamedSystem("mcap_log", McapLog(
        path, 1.0 / visualization.log_hz, inputs=[n for n in ports if n not in REQUIRED],
        cameras=cameras, horizon_size=horizon.size() // 3 if horizon is not None else 0,
        pad_ids=pad_ids, pad_size=pad_size,
        image_decimation={"down": visualization.mcap_image_decimation,
                          "stereo_left": visualization.mcap_stereo_decimation,
                          "stereo_right": visualization.mcap_stereo_decimation},
        grey=("stereo_left", "stereo_right"), jpeg_quality=visualization.mcap_jpeg_quality))
    for name, port in ports.items():
        builder.Connect(port, log.GetInputPort(name))
    for prefix in cameras:
        for suffix in ("_image", "_image_time"):
            builder.Connect(vehicle.port(prefix + suffix), log.GetInputPort(prefix + suffix))
    if horizon is not None:
        builder.Connect(horizon, log.GetInputPort("horizon"))
    return log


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
    diagnostics: Optional[RunDiagnostics] = None   # wall times and reports of the run


def build_diagram(scenario, meshcat=None, link=None, euroc_dir=None,
                  diagnostics: Optional[RunDiagnostics] = None, mcap_path=None) -> BuiltDiagram:
    """The scenario's diagram. `meshcat`: visualise there; `link`: the open MavlinkLink of a
    `mavlink` vehicle; `euroc_dir`: also record the stereo pair, IMU and truth as EuRoC;
    `diagnostics`: the run's logger of wall times and reports (a new one by default);
    `mcap_path`: also write the run as MCAP there (systems["mcap"]; finish() it after)."""
    s = scenario
    diagnostics = diagnostics if diagnostics is not None else RunDiagnostics()
    builder = DiagramBuilder()
    vehicle = add_vehicle(builder, s, link, diagnostics)
    camera = CameraModel.from_camera_config(s.sensors.down_camera)
    estimate = add_state_estimator(builder, s.estimator, s.sensors, s.vehicle, vehicle)
    if s.mission.kind == "scripted":
        mission = add_scripted_mission(builder, s.mission, s.planner, s.pad, vehicle.params,
                                       estimate.state_estimate)
    else:
        mission = add_search_and_land(
            builder, s.mission, s.planner, s.search, s.pad, s.pad_estimator, s.sensors.imu,
            s.vehicle, vehicle, estimate, camera, diagnostics,
            envelope=flight_envelope(s.controller.pampc, vehicle.params.tau_max))
    controller, control = add_controller(builder, s.controller, vehicle.params, camera,
                                         mission.state_estimate, mission.reference,
                                         mission.pad_estimate, diagnostics)
    if mission.supervisor is not None:
        switch = mission.systems.get("state_source")
        control = add_descent_override(
            builder, s.mission, s.controller.pampc, vehicle.params, control, mission.mode,
            mission.state_estimate, switch.GetOutputPort("source") if switch else None,
            imu=vehicle.port("imu") if s.vehicle.kind == "sim" else None,
            vehicle_config=s.vehicle, imu_rate_hz=s.sensors.imu.rate_hz,
            fallback=mission.systems.get("fallback_estimator"))
    builder.Connect(control, mission.control_input)
    builder.Connect(control, vehicle.system.GetInputPort("control"))
    builder.Connect(mission.vehicle_command, vehicle.system.GetInputPort("vehicle_command"))
    if vehicle.mavlink is not None and s.estimator.kind != "fcu":
        # PX4 gets our estimate as external vision, unless the estimate is PX4's own.
        builder.Connect(mission.state_estimate, vehicle.system.GetInputPort("state_estimate"))
        if estimate.vio is not None:     # ODOMETRY's reset counter, covariances and quality
            builder.Connect(estimate.vio.GetOutputPort("vio_status"),
                            vehicle.system.GetInputPort("vio_status"))
    if vehicle.mavlink is not None and mission.pad_estimate is not None:
        # The pad estimate to PX4 as LANDING_TARGET (its precision landing can use it).
        builder.Connect(mission.pad_estimate, vehicle.system.GetInputPort("pad_estimate"))

    log, reference_sample = add_flight_log(builder, s.visualization, s.sensors.down_camera.fps,
                                           vehicle, mission, control, estimate)
    visualizer = overlay = None
    if meshcat is not None:
        visualizer, overlay = add_meshcat(
            builder, meshcat, s.visualization, s.pad.size, s.estimator.kind != "ground_truth",
            vehicle, mission, camera, controller)
    systems = {"vehicle": vehicle.system, "controller": controller, **mission.systems}
    if estimate.vio is not None:
        systems["vio"] = estimate.vio
    if vehicle.mavlink is not None:
        systems["mavlink"] = vehicle.mavlink
    if euroc_dir is not None:
        from vioquad_drake.outputs.euroc_recorder import add_euroc_recorder
        systems["euroc"] = add_euroc_recorder(builder, vehicle.system, s.sensors, euroc_dir)
    if mcap_path is not None:
        systems["mcap"] = add_mcap_log(builder, mcap_path, s.visualization, s.pad.size,
                                       s.estimator.kind != "ground_truth", vehicle, mission,
                                       control, estimate, reference_sample, controller)
    if meshcat is not None:   # the replay's first view; the walls under their own path
        from vioquad_drake.outputs.replay_view import add_replay_view
        add_replay_view(builder, meshcat, s, vehicle.system)
    diagram = builder.Build()
    diagram.set_name(f"vioquad_{s.name}")
    ports = {"control": control, "reference": mission.reference, "mode": mission.mode,
             "state_estimate": mission.state_estimate, "true_state": vehicle.true_state,
             "pad_estimate": mission.pad_estimate}
    return BuiltDiagram(diagram=diagram, systems=systems, ports=ports, log=log,
                        down_camera=camera, overlay=overlay, visualizer=visualizer,
                        diagnostics=diagnostics)
