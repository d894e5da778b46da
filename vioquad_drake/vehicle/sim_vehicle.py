"""`SimVehicle`: the simulated quadrotor as one Diagram, the drop-in for `MavlinkVehicle`.

Inside: a MultibodyPlant (the project's quadrotor, the ground and the pad, point contact on
the landing gear), four rotors through Drake's `Propeller`, first-order motor lag with thrust
limits (a Saturation and a discrete LinearSystem), the PX4-like `BodyRateController`, the air
(mean wind and Dryden turbulence, `DrydenTurbulence`) and its drag (`WindForce`: rotor and body
drag from the airspeed), and the conversion of Drake's floating-body state to `true_state`.

Ports: in `control` (4), `vehicle_command` (3); out `true_state` (13),
`vehicle_status` (VehicleStatus), plus `rotor_thrusts` (4, N), `true_pad_state` (13),
`query_object` (for Meshcat and cameras), `contact_results` and `gear_contact` (1).
"""

import dataclasses

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Box, Role, Sphere
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.math import SpatialVelocity
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import (AddMultibodyPlantSceneGraph, DiscreteContactApproximation,
                                     ExternallyAppliedSpatialForceMultiplexer, Propeller,
                                     PropellerInfo)
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import LinearSystem, Saturation

from vioquad_drake.core.paths import add_project_packages
from vioquad_drake.core.port_types import GRAVITY, VEHICLE_COMMAND_SIZE, VehicleStatus
from vioquad_drake.core.state_conversion import drake_to_state
from vioquad_drake.vehicle import world as world_module
from vioquad_drake.vehicle.body_rate_controller import BodyRateController
from vioquad_drake.vehicle.render_engine import engine_report, resolve_engine
from vioquad_drake.vehicle.sensors import add_sensors
from vioquad_drake.vehicle.dryden_turbulence import DrydenTurbulence
from vioquad_drake.vehicle.wind_force import WindForce


@dataclasses.dataclass
class VehicleParams:
    """Physical parameters read back from the model and the scenario."""
    mass: float
    inertia: np.ndarray          # 3x3 about the CoM, body frame
    rotor_xy: np.ndarray         # 4x2, body frame
    max_rotor_thrust: float
    rest_height: float           # h_r: CoM height when resting on the gear
    motor_time_constant: float
    thrust_coefficient: float = 5.84e-6   # N/(rad/s)^2: rotor speed from thrust

    @property
    def tau_max(self) -> float:
        """Mass-normalised thrust with every rotor at its limit (4.21)."""
        return len(self.rotor_xy) * self.max_rotor_thrust / self.mass

    @property
    def hover_rotor_thrust(self) -> float:
        return self.mass * GRAVITY / len(self.rotor_xy)


def lowest_collision_point(plant, scene_graph, body) -> float:
    """The lowest point (body z) of the body's spheres and boxes."""
    inspector = scene_graph.model_inspector()
    lowest = np.inf
    for geometry_id in plant.GetCollisionGeometriesForBody(body):
        shape = inspector.GetShape(geometry_id)
        X_BG = inspector.GetPoseInFrame(geometry_id)
        if isinstance(shape, Sphere):
            lowest = min(lowest, X_BG.translation()[2] - shape.radius())
        elif isinstance(shape, Box):
            half = np.array([shape.width(), shape.depth(), shape.height()]) / 2
            corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1)
                                for sz in (-1, 1)]) * half
            lowest = min(lowest, float(np.min((X_BG.multiply(corners.T))[2])))
    if not np.isfinite(lowest):
        raise ValueError(f"body {body.name()} has no sphere or box collision geometry")
    return float(lowest)


def add_vehicle_and_world(plant, vehicle_config, world_config, pad_config):
    """Parse the vehicle model, add the ground and the pad, finalise: (model, body, world)."""
    parser = Parser(plant)
    add_project_packages(parser)
    (model,) = parser.AddModels(url=vehicle_config.model)
    body = plant.GetBodyByName("base_link", model)
    world = world_module.add_world(plant, world_config, pad_config)
    plant.Finalize()
    return model, body, world


def rotor_poses(plant, model) -> list:
    """X_BP of the model's rotor frames `rotor_1` .. `rotor_4` (PX4 quad-X order)."""
    return [plant.GetFrameByName(f"rotor_{i}", model).GetFixedPoseInBodyFrame()
            for i in range(1, 5)]


def read_vehicle_params(plant, scene_graph, body, model, vehicle_config) -> VehicleParams:
    """Mass, inertia, rotor layout and h_r from the model; rotor limits from the scenario."""
    rotor_xy = np.array([X.translation()[:2] for X in rotor_poses(plant, model)])
    return VehicleParams(
        mass=body.default_mass(),
        inertia=body.default_rotational_inertia().CopyToFullMatrix3(),
        rotor_xy=rotor_xy, max_rotor_thrust=vehicle_config.rotors.max_thrust,
        rest_height=-lowest_collision_point(plant, scene_graph, body),
        motor_time_constant=vehicle_config.rotors.time_constant,
        thrust_coefficient=vehicle_config.rotors.thrust_coefficient)


def hide_from_own_cameras(plant, scene_graph, body) -> None:
    """The vehicle's own geometry is never seen by its cameras: no perception role."""
    inspector = scene_graph.model_inspector()
    frame_id = plant.GetBodyFrameIdOrThrow(body.index())
    for gid in inspector.GetGeometries(frame_id, Role.kPerception):
        scene_graph.RemoveRole(plant.get_source_id(), gid, Role.kPerception)


def initial_body_pose(vehicle_config, rest_height: float) -> RigidTransform:
    """The scenario's start: x, y (and z, else resting on the gear) and yaw."""
    p = list(vehicle_config.initial_position)
    z = p[2] if len(p) == 3 else rest_height
    return RigidTransform(RollPitchYaw(0, 0, vehicle_config.initial_yaw), [p[0], p[1], z])


class TrueState(LeafSystem):
    """Drake's floating-body state (13) -> `true_state` [r, v, q_WB, omega_B]."""

    def __init__(self):
        super().__init__()
        self.DeclareVectorInputPort("plant_state", 13)
        self.DeclareVectorOutputPort("true_state", 13, self._calc)

    def _calc(self, context, output):
        output.SetFromVector(drake_to_state(self.get_input_port(0).Eval(context)))


class SimVehicleStatus(LeafSystem):
    """`vehicle_status` of the simulated vehicle: armed from the command, landed from contact."""

    def __init__(self, plant, body):
        super().__init__()
        self._body_index = body.index()
        self._command = self.DeclareVectorInputPort("vehicle_command", VEHICLE_COMMAND_SIZE)
        self._state = self.DeclareVectorInputPort("true_state", 13)
        self._contacts = self.DeclareAbstractInputPort(
            "contact_results", plant.get_contact_results_output_port().Allocate())
        self.DeclareAbstractOutputPort("vehicle_status", lambda: AbstractValue.Make(VehicleStatus()),
                                       self._calc)
        self.DeclareVectorOutputPort("gear_contact", 1, lambda c, out: out.SetFromVector(
            [1.0 if self.in_contact(c) else 0.0]))

    def in_contact(self, context) -> bool:
        results = self._contacts.Eval(context)
        for i in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(i)
            if self._body_index in (info.bodyA_index(), info.bodyB_index()):
                return True
        return False

    def _calc(self, context, output):
        cmd = self._command.Eval(context)
        state = self._state.Eval(context)
        armed = bool(cmd[0] > 0.5)
        landed = self.in_contact(context) and float(np.linalg.norm(state[3:6])) < 0.1
        output.set_value(VehicleStatus(armed=armed, mode="offboard" if armed else "manual",
                                       landed=landed, link_ok=True, battery_v=16.2))


class SimVehicle(Diagram):
    """The simulated vehicle (see the module docstring for ports) from its sections: `vehicle`
    (VehicleConfig), `world` (WorldConfig), `pad` (PadConfig); with `sensors` (SensorsConfig)
    its cameras and IMU are added, with `faults` (FaultsConfig) their faults. `seed` draws the
    turbulence and the camera faults."""

    def __init__(self, vehicle, world, pad, sensors=None, faults=None, seed: int = 0):
        super().__init__()
        vc = vehicle
        builder = DiagramBuilder()
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=vc.time_step)
        plant.set_discrete_contact_approximation(DiscreteContactApproximation.kLagged)
        world_config = world
        model, body, world = add_vehicle_and_world(plant, vc, world, pad)
        self.plant, self.scene_graph, self.body, self.world = plant, scene_graph, body, world
        self.params = read_vehicle_params(plant, scene_graph, body, model, vc)
        hide_from_own_cameras(plant, scene_graph, body)
        plant.SetDefaultFloatingBaseBodyPose(body, initial_body_pose(vc, self.params.rest_height))

        X_BP = rotor_poses(plant, model)
        # Rotors: thrust (N) along each rotor frame's +z, reaction torque spin * k_m * thrust.
        infos = [PropellerInfo(body.index(), X, 1.0, s * vc.rotors.moment_ratio)
                 for X, s in zip(X_BP, vc.rotors.spin)]
        propellers = builder.AddNamedSystem("propellers", Propeller(infos))
        builder.Connect(plant.get_body_poses_output_port(), propellers.get_body_poses_input_port())

        # Motor lag, exactly discretised at the plant step: f+ = a f + (1 - a) sat(cmd).
        a = float(np.exp(-vc.time_step / vc.rotors.time_constant))
        saturation = builder.AddNamedSystem("rotor_limits", Saturation(
            np.zeros(4), np.full(4, vc.rotors.max_thrust)))
        motors = builder.AddNamedSystem("motors", LinearSystem(
            A=a * np.eye(4), B=(1 - a) * np.eye(4), C=np.eye(4), D=np.zeros((4, 4)),
            time_period=vc.time_step))
        self.motors = motors
        builder.Connect(saturation.get_output_port(), motors.get_input_port())
        builder.Connect(motors.get_output_port(), propellers.get_command_input_port())

        rate_controller = builder.AddNamedSystem("rate_controller", BodyRateController(
            vc.rate_controller, self.params.inertia, self.params.mass, self.params.rotor_xy,
            vc.rotors))
        self.rate_controller = rate_controller
        body_state = plant.get_state_output_port(model)
        builder.Connect(body_state, rate_controller.GetInputPort("plant_state"))
        builder.Connect(rate_controller.get_output_port(), saturation.get_input_port())

        # The air: its velocity (mean + Dryden turbulence) and the drag from the airspeed.
        turbulence = builder.AddNamedSystem("turbulence", DrydenTurbulence(vc.wind, seed + 101))
        builder.Connect(body_state, turbulence.get_input_port())
        wind = builder.AddNamedSystem("wind", WindForce(
            body.index(), X_BP, vc.rotors.thrust_coefficient, vc.aero))
        builder.Connect(body_state, wind.GetInputPort("plant_state"))
        builder.Connect(motors.get_output_port(), wind.GetInputPort("rotor_thrusts"))
        builder.Connect(turbulence.get_output_port(), wind.GetInputPort("wind_velocity"))
        self.turbulence = turbulence
        forces = builder.AddNamedSystem("applied_forces",
                                        ExternallyAppliedSpatialForceMultiplexer(2))
        builder.Connect(propellers.get_spatial_forces_output_port(), forces.get_input_port(0))
        builder.Connect(wind.get_output_port(), forces.get_input_port(1))
        builder.Connect(forces.get_output_port(), plant.get_applied_spatial_force_input_port())

        true_state = builder.AddNamedSystem("true_state", TrueState())
        builder.Connect(body_state, true_state.get_input_port())
        status = builder.AddNamedSystem("status", SimVehicleStatus(plant, body))
        builder.Connect(true_state.get_output_port(), status.GetInputPort("true_state"))
        builder.Connect(plant.get_contact_results_output_port(),
                        status.GetInputPort("contact_results"))

        builder.ExportInput(rate_controller.GetInputPort("control"), "control")
        command_port = builder.ExportInput(rate_controller.GetInputPort("vehicle_command"),
                                           "vehicle_command")
        builder.ConnectInput(command_port, status.GetInputPort("vehicle_command"))
        builder.ExportOutput(true_state.get_output_port(), "true_state")
        builder.ExportOutput(status.GetOutputPort("vehicle_status"), "vehicle_status")
        builder.ExportOutput(status.GetOutputPort("gear_contact"), "gear_contact")
        builder.ExportOutput(motors.get_output_port(), "rotor_thrusts")
        builder.ExportOutput(scene_graph.get_query_output_port(), "query_object")
        builder.ExportOutput(plant.get_contact_results_output_port(), "contact_results")
        builder.ExportOutput(world_module.add_true_pad_state(builder, world), "true_pad_state")
        self.camera_models = {}
        if sensors is not None:
            self.camera_models = add_sensors(builder, self, sensors, faults, seed, world_config)
        # "gl" or "vtk" (None without rendered cameras): the engine the cameras render with.
        rendered = self.camera_models and sensors.model == "rendered"
        self.render_engine = resolve_engine(sensors.render_engine) if rendered else None
        builder.BuildInto(self)

    def summary_fields(self, root_context) -> dict:
        """summary.json's `render_engine` and `render_display`."""
        return engine_report(self.render_engine)

    def set_rotor_thrusts(self, vehicle_context, thrusts) -> None:
        """Start the motors (and the rate controller's held output) at given thrusts."""
        thrusts = np.asarray(thrusts, dtype=float)
        motors_context = self.GetMutableSubsystemContext(self.motors, vehicle_context)
        motors_context.SetDiscreteState(thrusts)
        rc_context = self.GetMutableSubsystemContext(self.rate_controller, vehicle_context)
        s = rc_context.get_discrete_state_vector().CopyToVector()
        s[9:13] = thrusts
        rc_context.SetDiscreteState(s)

    def set_body_state(self, vehicle_context, position, yaw=0.0, velocity=(0.0, 0.0, 0.0),
                       rpy=None) -> None:
        plant_context = self.GetMutableSubsystemContext(self.plant, vehicle_context)
        rpy = RollPitchYaw(0.0, 0.0, yaw) if rpy is None else RollPitchYaw(rpy)
        self.plant.SetFloatingBaseBodyPoseInWorldFrame(
            plant_context, self.body, RigidTransform(rpy, np.asarray(position, dtype=float)))
        self.plant.SetFreeBodySpatialVelocity(plant_context, self.body, SpatialVelocity(
            np.zeros(3), np.asarray(velocity, dtype=float)))
