"""The CameraConfigs of the simulated vehicle's cameras, as the scenario's `sensors` section
turns them on: shared by the rendered cameras (sensors.py) and the measurement-level ones
(measurement_sensors.py)."""

from __future__ import annotations

import copy

from pydrake.common.schema import Transform
from pydrake.math import RigidTransform

__all__ = ["enabled_cameras", "right_camera_config"]


def right_camera_config(left, baseline: float):
    """The stereo pair's right camera: the left one moved `baseline` along its optical +x."""
    right = copy.deepcopy(left)
    right.name = (left.name.replace("left", "right") if "left" in left.name
                  else left.name + "_right")
    X_PB = left.X_PB.GetDeterministicValue()
    X_BC = left.X_BC.GetDeterministicValue()
    right.X_PB = Transform(X_PB @ X_BC @ RigidTransform([baseline, 0.0, 0.0]) @ X_BC.inverse())
    return right


def enabled_cameras(sc) -> dict:
    """port prefix -> CameraConfig for the cameras the SensorsConfig `sc` turns on."""
    cameras = {}
    if sc.down_camera_enabled:
        cameras["down"] = sc.down_camera
    if sc.stereo.enabled:
        cameras["stereo_left"] = sc.stereo.camera
        cameras["stereo_right"] = right_camera_config(sc.stereo.camera, sc.stereo.baseline)
    return cameras
