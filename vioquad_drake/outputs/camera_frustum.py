"""The down camera's view frustum in Meshcat, attached to the vehicle's body so that it moves
with the MeshcatVisualizer's transform of that body.

Lines are drawn once, in the body frame, under the visualizer's path of the body
(`/drake/<prefix>/<model instance>/<body>`); the visualizer deletes its tree when the
diagram initialises, so they are (re)drawn at the first publish after that.
"""

import numpy as np
from pydrake.geometry import Rgba
from pydrake.systems.framework import LeafSystem

FRUSTUM_COLOUR = Rgba(1.0, 0.55, 0.0, 1.0)


def frustum_segments(camera_model, depth: float):
    """(start (3, n), end (3, n)) in the body frame: four rays from the optical centre to the
    image corners at `depth`, the far rectangle, and a tick on its top edge (image up)."""
    k = camera_model.intrinsics
    corners_px = np.array([[-0.5, -0.5], [k.width - 0.5, -0.5], [k.width - 0.5, k.height - 0.5],
                           [-0.5, k.height - 0.5]])
    rays = np.column_stack([(corners_px[:, 0] - k.cx) / k.fx, (corners_px[:, 1] - k.cy) / k.fy,
                            np.ones(4)]) * depth
    top_mid = np.array([[(k.width / 2 - 0.5 - k.cx) / k.fx, (-0.5 - k.cy) / k.fy, 1.0]]) * depth
    tick = top_mid + np.array([[0.0, -0.15 * depth, 0.0]])
    centre = np.zeros((1, 3))
    start_C = np.vstack([np.repeat(centre, 4, axis=0), rays, top_mid])
    end_C = np.vstack([rays, np.roll(rays, -1, axis=0), tick])
    X_BC = camera_model.X_BC
    return X_BC.multiply(start_C.T), X_BC.multiply(end_C.T)


def body_path(plant, body, prefix: str = "visual") -> str:
    """The MeshcatVisualizer's path of a body's frame."""
    instance = plant.GetModelInstanceName(body.model_instance())
    return f"/drake/{prefix}/{instance}/{body.name()}"


class CameraFrustum(LeafSystem):
    """Draws the frustum of `camera_model` under `path` (no ports)."""

    def __init__(self, meshcat, camera_model, path: str, depth: float = 1.0):
        super().__init__()
        self._meshcat = meshcat
        self._path = path + "/down_camera_frustum"
        self._segments = frustum_segments(camera_model, depth)
        self._drawn = False
        self.DeclareInitializationPublishEvent(self._reset)
        self.DeclarePeriodicPublishEvent(period_sec=0.5, offset_sec=0.0, publish=self._draw)

    def _reset(self, context):
        self._drawn = False

    def _draw(self, context):
        if not self._drawn:
            start, end = self._segments
            self._meshcat.SetLineSegments(self._path, start, end, 2.0, FRUSTUM_COLOUR)
            self._drawn = True


def add_camera_frustum(builder, meshcat, vehicle, camera_model, prefix: str = "visual"):
    """The frustum on a SimVehicle's body (nothing for other vehicles)."""
    plant = getattr(vehicle, "plant", None)
    body = getattr(vehicle, "body", None)
    if plant is None or body is None:
        return None
    return builder.AddNamedSystem("down_camera_frustum", CameraFrustum(
        meshcat, camera_model, body_path(plant, body, prefix)))
