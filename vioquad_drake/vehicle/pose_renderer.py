"""Render the scenario's world from a camera posed anywhere: the sensors' own cameras
(`sensors.add_cameras`) on `RenderWorld`'s kinematic vehicle. `PoseRenderer` renders one image
at a body pose without simulating; `add_camera_world` puts the same world in a diagram whose
`state` input is driven by any source (sampled cameras with capture times, as on SimVehicle).
For tests and benchmarks of the vision components (ground truth: the world's pad pose
`world.X_WA`). A still pad only (RenderWorld's plant has one free body).
"""

from __future__ import annotations

import copy

import numpy as np
from pydrake.geometry import Role
from pydrake.math import RigidTransform
from pydrake.systems.framework import DiagramBuilder

from vioquad_drake.vehicle.render_world import RenderWorld


def body_state(X_WB: RigidTransform, v_W=(0.0, 0.0, 0.0), omega_B=(0.0, 0.0, 0.0)) -> np.ndarray:
    """The 13-state [r, v, q_WB, omega_B] of a body pose."""
    q = X_WB.rotation().ToQuaternion()
    return np.concatenate([X_WB.translation(), v_W, [q.w(), q.x(), q.y(), q.z()], omega_B])


def camera_only_sensors(sensors, camera: str = "down"):
    """A copy of the SensorsConfig with only the named camera on, no IMU."""
    sensors = copy.deepcopy(sensors)
    sensors.down_camera_enabled = camera == "down"
    sensors.stereo.enabled = camera.startswith("stereo")
    sensors.imu.enabled = False
    return sensors


def add_camera_world(builder, vehicle, world, pad, sensors, with_pad: bool = True,
                     name: str = "render_world", faults=None, seed: int = 0) -> RenderWorld:
    """RenderWorld with the cameras `sensors` enables (ports `state` in; `<camera>_image`,
    `<camera>_image_time`, `true_pad_state` out), with `faults` applied to their frames;
    `with_pad=False` hides the pad from them."""
    world = builder.AddNamedSystem(name, RenderWorld(vehicle, world, pad, sensors=sensors,
                                                     faults=faults, seed=seed))
    if not with_pad:
        _remove_pad(world.scene_graph, world.plant)
    return world


def _remove_pad(scene_graph, plant):
    inspector = scene_graph.model_inspector()
    removed = 0
    for gid in inspector.GetAllGeometryIds(Role.kPerception):
        if inspector.GetName(gid).endswith("landing_pad"):
            scene_graph.RemoveRole(plant.get_source_id(), gid, Role.kPerception)
            removed += 1
    if removed == 0:
        raise RuntimeError("with_pad=False: the world has no 'landing_pad' geometry")


class PoseRenderer:
    """`render(X_WB)` -> the named camera's RGBA image (H, W, 4) uint8 seen from body pose X_WB;
    `render_camera(X_WC)` poses the camera itself. `with_pad=False` removes the pad from what the
    cameras see (its perception role), leaving the rest of the world."""

    def __init__(self, vehicle, world, pad, sensors, camera: str = "down",
                 with_pad: bool = True):
        sensors = camera_only_sensors(sensors, camera)
        # rendered on demand: a synchronous camera (an async one only holds its last frame)
        sensors.down_camera.output_delay = 0.0
        sensors.stereo.camera.output_delay = 0.0
        builder = DiagramBuilder()
        self.world = add_camera_world(builder, vehicle, world, pad, sensors, with_pad)
        builder.ExportInput(self.world.GetInputPort("state"), "state")
        self.diagram = builder.Build()
        self.context = self.diagram.CreateDefaultContext()
        self.camera_model = self.world.camera_models[camera]
        self._sensor = self.world.GetSubsystemByName(f"{camera}_camera")
        self._sensor_context = self._sensor.GetMyContextFromRoot(self.context)
        self.X_WA = self.world.world.X_WA
        self.layout = self.world.world.layout

    def render(self, X_WB: RigidTransform) -> np.ndarray:
        self.diagram.get_input_port(0).FixValue(self.context, body_state(X_WB))
        image = self._sensor.color_image_output_port().Eval(self._sensor_context)
        return np.array(image.data, copy=True)

    def render_camera(self, X_WC: RigidTransform) -> np.ndarray:
        return self.render(X_WC @ self.camera_model.X_BC.inverse())
