"""Rendering the vehicle's cameras at chosen poses, outside a simulation: a `SimVehicle` with
its world and sensors in a small diagram, for tests and benchmarks of anything that consumes
images (the pad estimator, the VIO front end, the world's texture).

    rig = RenderRig(scenario.vehicle, scenario.world, scenario.pad, scenario.sensors)
    rgba = rig.render("down", RigidTransform(RollPitchYaw(0, 0, 1.2), [4, 4, 1.5]))
"""

from __future__ import annotations

import copy

import cv2
import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.framework import DiagramBuilder

from vioquad_drake.vehicle.sim_vehicle import SimVehicle


class RenderRig:
    """A SimVehicle with the cameras of `sensors` (SensorsConfig), its `vehicle`, `world` and
    `pad` sections as SimVehicle's; no faults (the rendered view itself), every camera
    synchronous, with the engine `sensors.render_engine` resolves to (`vehicle.render_engine`)."""

    def __init__(self, vehicle, world, pad, sensors):
        # rendered on demand: synchronous cameras (an async one only holds its last frame)
        sensors = copy.deepcopy(sensors)
        sensors.down_camera.output_delay = 0.0
        sensors.stereo.camera.output_delay = 0.0
        builder = DiagramBuilder()
        self.vehicle = builder.AddNamedSystem("vehicle", SimVehicle(vehicle, world, pad,
                                                                    sensors=sensors))
        for name in ("control", "vehicle_command"):
            builder.ExportInput(self.vehicle.GetInputPort(name), name)
        self.diagram = builder.Build()
        self.context = self.diagram.CreateDefaultContext()
        self._vehicle_context = self.vehicle.GetMyContextFromRoot(self.context)
        self.camera_models = self.vehicle.camera_models

    def set_pose(self, X_WB: RigidTransform):
        plant = self.vehicle.plant
        plant_context = plant.GetMyMutableContextFromRoot(self.context)
        plant.SetFloatingBaseBodyPoseInWorldFrame(plant_context, self.vehicle.body, X_WB)

    def render(self, camera: str, X_WB: RigidTransform | None = None) -> np.ndarray:
        """The colour image (h, w, 4 uint8, a copy) of camera "down", "stereo_left" or
        "stereo_right" with the body at X_WB (default: where it is)."""
        if camera not in self.camera_models:
            raise KeyError(f"camera {camera!r} is not enabled (enabled: {list(self.camera_models)})")
        if X_WB is not None:
            self.set_pose(X_WB)
        sensor = self.vehicle.GetSubsystemByName(f"{camera}_camera")
        port = sensor.color_image_output_port()
        return port.Eval(sensor.GetMyContextFromRoot(self.context)).data.copy()

    def grey(self, camera: str, X_WB: RigidTransform | None = None) -> np.ndarray:
        return cv2.cvtColor(self.render(camera, X_WB), cv2.COLOR_RGBA2GRAY)
