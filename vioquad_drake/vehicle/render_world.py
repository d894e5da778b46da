"""A render-only copy of the world for the MAVLink vehicle: the scenario's ground and pad and the
project's quadrotor as a free body, posed kinematically from a 13-state (in SITL the ground
truth of HIL_STATE_QUATERNION, on hardware the autopilot's estimate) through Drake's
`MultibodyPositionToGeometryPose`. Its SceneGraph serves Meshcat and, in SITL, the rendered
cameras. The plant is never simulated; it also gives the vehicle's parameters (mass, rotor
limits, h_r) as SimVehicle reads them.

Ports: in `state` (13); out `query_object`, `true_pad_state` (13). Its cameras render with
the engine `sensors.render_engine` resolves to (vehicle/render_engine.py), as SimVehicle's.
"""

import numpy as np
from pydrake.geometry import SceneGraph
from pydrake.multibody.plant import MultibodyPlant
from pydrake.common.eigen_geometry import Quaternion
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.tree import BodyIndex
from pydrake.systems.framework import BasicVector, Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.rendering import MultibodyPositionToGeometryPose

from vioquad_drake.config.loader import ScenarioError
from vioquad_drake.vehicle import world as world_module
from vioquad_drake.vehicle.render_engine import engine_report, resolve_engine
from vioquad_drake.vehicle.measurement_sensors import add_measurement_cameras
from vioquad_drake.vehicle.sensors import add_cameras
from vioquad_drake.vehicle.sim_vehicle import (add_vehicle_and_world, hide_from_own_cameras,
                                               initial_body_pose, read_vehicle_params)


class StateToPositions(LeafSystem):
    """13-state [r, v, q_WB, omega] -> the free body's generalised positions [q_WB, r]; a NaN
    state (no data yet) poses the vehicle at `fallback`."""

    def __init__(self, fallback):
        super().__init__()
        self._fallback = np.asarray(fallback, dtype=float)
        self.DeclareVectorInputPort("state", 13)
        self.DeclareVectorOutputPort("positions", BasicVector(7), self._calc)

    def _calc(self, context, output):
        x = self.get_input_port(0).Eval(context)
        q = x[6:10]
        if not (np.all(np.isfinite(x[0:10])) and np.linalg.norm(q) > 0.5):
            output.SetFromVector(self._fallback)
            return
        output.SetFromVector(np.concatenate([q / np.linalg.norm(q), x[0:3]]))


class StateToBodyPoses(LeafSystem):
    """13-state -> the render plant's body poses (the posed body's from the state, the others
    where the world welds them): what measurement-level cameras read in SITL."""

    def __init__(self, plant, body_index, fallback):
        super().__init__()
        context = plant.CreateDefaultContext()
        self._poses = [plant.EvalBodyPoseInWorld(context, plant.get_body(BodyIndex(i)))
                       for i in range(plant.num_bodies())]
        self._index, self._fallback = int(body_index), np.asarray(fallback, dtype=float)
        self.DeclareVectorInputPort("state", 13)
        self.DeclareAbstractOutputPort("body_poses", lambda: AbstractValue.Make(
            [RigidTransform()]), self._calc)

    def _calc(self, context, output):
        x = self.get_input_port(0).Eval(context)
        q, r = x[6:10], x[0:3]
        if not (np.all(np.isfinite(x[0:10])) and np.linalg.norm(q) > 0.5):
            q, r = self._fallback[0:4], self._fallback[4:7]
        poses = list(self._poses)
        poses[self._index] = RigidTransform(Quaternion(q / np.linalg.norm(q)), r)
        output.set_value(poses)


class RenderWorld(Diagram):
    """See the module docstring. Attributes `plant`, `scene_graph`, `body`, `world`, `params`,
    `camera_models` as SimVehicle's. Sections as SimVehicle's; with `sensors` the enabled
    cameras are added (never the IMU: this body is posed, not simulated)."""

    def __init__(self, vehicle, world, pad, sensors=None, faults=None, seed: int = 0):
        super().__init__()
        if pad.motion.kind != "still":
            raise ScenarioError("key 'pad.motion.kind': a moving pad is simulated only (vehicle "
                                "kind 'sim'); over MAVLink the pad is still")
        vc, world_config = vehicle, world
        builder = DiagramBuilder()
        scene_graph = builder.AddNamedSystem("scene_graph", SceneGraph())
        plant = MultibodyPlant(time_step=0.0)
        plant.set_name("render_plant")
        plant.RegisterAsSourceForSceneGraph(scene_graph)
        model, body, world = add_vehicle_and_world(plant, vc, world, pad)
        if plant.num_positions() != 7:
            raise ValueError(f"render world: expected one free body (7 positions), the plant has "
                             f"{plant.num_positions()}")
        self.plant, self.scene_graph, self.body, self.world = plant, scene_graph, body, world
        self._pad_size = float(pad.size)
        self.params = read_vehicle_params(plant, scene_graph, body, model, vc)

        hide_from_own_cameras(plant, scene_graph, body)
        X_WB0 = initial_body_pose(vc, self.params.rest_height)
        fallback = np.concatenate([X_WB0.rotation().ToQuaternion().wxyz(), X_WB0.translation()])
        to_positions = builder.AddNamedSystem("state_to_positions", StateToPositions(fallback))
        to_pose = builder.AddNamedSystem("to_geometry_pose", MultibodyPositionToGeometryPose(plant))
        builder.Connect(to_positions.get_output_port(), to_pose.get_input_port())
        builder.Connect(to_pose.get_output_port(),
                        scene_graph.get_source_pose_port(plant.get_source_id()))
        builder.ExportInput(to_positions.get_input_port(), "state")
        builder.ExportOutput(scene_graph.get_query_output_port(), "query_object")
        builder.ExportOutput(world_module.add_true_pad_state(builder, world), "true_pad_state")
        self.camera_models = {}
        measured = sensors is not None and sensors.model == "measurement"
        if measured:          # SITL with measurement-level cameras: nothing is rendered
            poses = builder.AddNamedSystem("state_to_body_poses",
                                           StateToBodyPoses(plant, body.index(), fallback))
            builder.ConnectInput("state", poses.get_input_port())
            self.camera_models = add_measurement_cameras(
                builder, self, sensors, world_config, faults, seed,
                body_poses=poses.get_output_port())
        elif sensors is not None:
            self.camera_models = add_cameras(builder, self, sensors, faults, seed)
        # "gl" or "vtk" (None without rendered cameras), as SimVehicle's
        self.render_engine = (resolve_engine(sensors.render_engine)
                              if self.camera_models and not measured else None)
        builder.BuildInto(self)

    def summary_fields(self, root_context) -> dict:
        """summary.json's `render_engine` and `render_display` (SITL's rendered cameras)."""
        return engine_report(self.render_engine)

    def ground_height(self, x: float, y: float) -> float:
        """The top of what the gear can rest on at (x, y): the pad's surface over its footprint
        (a raised pad stands on a pedestal), else the ground at z = 0."""
        p_AQ = self.world.X_WA.inverse() @ np.array([x, y, 0.0])
        half = self._pad_size / 2
        inside = abs(p_AQ[0]) <= half and abs(p_AQ[1]) <= half
        return max(float(self.world.X_WA.translation()[2]), 0.0) if inside else 0.0

    def highest_surface(self) -> float:
        return max(float(self.world.X_WA.translation()[2]), 0.0)
