"""How the Meshcat replay opens: the camera above and behind the vehicle's start, looking at the
middle of what the mission covers (the start, the pad, the search area or the waypoints), far
enough back to frame all of it; and the textured walls under their own top-level path
(`/walls`), so that the replay's scene tree hides them with one checkbox.

MeshcatVisualizer draws every illustration geometry under `/drake/<prefix>/<frame>/<geometry>`
(names with `::` as `/`), the walls deep inside the world's model there; `ReplayWalls` deletes
that copy and draws the same mesh at `/walls` each time the diagram initialises (after the
visualizer has (re)drawn the scene: systems added later publish later).
"""

from __future__ import annotations

import numpy as np
from pydrake.geometry import Mesh, Role
from pydrake.systems.framework import LeafSystem

WALLS_PATH = "/walls"
VIEW_ELEVATION = 0.9        # camera height over its horizontal distance to the target
MIN_DISTANCE_M = 4.0


def mission_area(scenario) -> np.ndarray:
    """(n, 2) points in W (x, y) the mission covers: the start, the pad and the search area
    (search and land) or the waypoints (scripted)."""
    s = scenario
    points = [s.vehicle.initial_position[:2], s.pad.position[:2]]
    if s.mission.kind == "search_and_land":
        x0, x1 = s.search.x_range
        points += [[x, y] for x in (x0, x1) for y in (min(s.search.y_lines),
                                                       max(s.search.y_lines))]
    else:
        points += [w[:2] for w in s.mission.waypoints]
    return np.asarray(points, float)


def replay_camera_pose(scenario, vertical_fov_deg: float = 75.0):
    """(camera position, target) in W: the target the middle of the mission area on the
    ground; the camera behind the start (opposite the target; along -x of the start yaw when
    the start is the middle) and above it, far enough for the area to fill most of the
    view."""
    area = mission_area(scenario)
    target = np.append((area.min(axis=0) + area.max(axis=0)) / 2.0, 0.0)
    start = np.asarray(scenario.vehicle.initial_position[:2], float)
    away = start - target[:2]
    if np.linalg.norm(away) < 0.5:
        yaw = scenario.vehicle.initial_yaw
        away = -np.array([np.cos(yaw), np.sin(yaw)])
    away /= np.linalg.norm(away)
    radius = 0.5 * float(np.linalg.norm(area.max(axis=0) - area.min(axis=0)))
    # the area's radius fills 60 % of the view's half height at this slant distance
    distance = max(MIN_DISTANCE_M, 1.6 * radius / np.tan(np.radians(vertical_fov_deg) / 2))
    horizontal = distance / np.hypot(1.0, VIEW_ELEVATION)
    camera = target + np.append(away * horizontal, VIEW_ELEVATION * horizontal)
    return camera, target


def walls_geometry(scene_graph, prefix: str = "visual"):
    """(the visualizer's path of the walls, the Mesh, the pose of the mesh in W) of the textured
    world's walls (illustration geometry named `walls`), or None."""
    inspector = scene_graph.model_inspector()
    for geometry_id in inspector.GetAllGeometryIds(Role.kIllustration):
        name = inspector.GetName(geometry_id)
        if name.split("::")[-1] != "walls":
            continue
        frame_id = inspector.GetFrameId(geometry_id)
        frame = ("" if frame_id == inspector.world_frame_id()
                 else "/" + inspector.GetName(frame_id).replace("::", "/"))
        shape = inspector.GetShape(geometry_id)
        if not isinstance(shape, Mesh):
            return None
        path = f"/drake/{prefix}{frame}/{name.replace('::', '/')}"
        # The walls' model is static: its frame is fixed where the world model put it.
        return path, shape, inspector.GetPoseInFrame(geometry_id)
    return None


class ReplayWalls(LeafSystem):
    """Moves the walls to WALLS_PATH (see the module docstring); no ports."""

    def __init__(self, meshcat, visualizer_path: str, mesh: Mesh, X_WG):
        super().__init__()
        self._meshcat, self._from, self._mesh, self._X_WG = meshcat, visualizer_path, mesh, X_WG
        self.DeclareInitializationPublishEvent(self._move)

    def _move(self, context):
        self._meshcat.Delete(self._from)
        self._meshcat.SetObject(WALLS_PATH, self._mesh)
        self._meshcat.SetTransform(WALLS_PATH, self._X_WG)


def add_replay_view(builder, meshcat, scenario, vehicle, prefix: str = "visual"):
    """The replay's first view and the walls' own path (a SimVehicle with the textured world;
    for other vehicles only the camera)."""
    camera, target = replay_camera_pose(scenario)
    meshcat.SetCameraPose(camera, target)
    scene_graph = getattr(vehicle, "scene_graph", None)
    walls = walls_geometry(scene_graph, prefix) if scene_graph is not None else None
    if walls is None:
        return None
    return builder.AddNamedSystem("replay_walls", ReplayWalls(meshcat, *walls))
