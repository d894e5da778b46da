"""The replay opens above and behind the start, framing the mission; the walls have their own
path in the scene tree."""

import numpy as np
import pytest
from pydrake.geometry import Meshcat, MeshcatParams
from pydrake.systems.analysis import Simulator

from vioquad_drake.config.scenario import load_scenario
from vioquad_drake.outputs.replay_view import (WALLS_PATH, mission_area, replay_camera_pose,
                                               walls_geometry)


@pytest.mark.parametrize("name", ["sim_landing", "hover", "vio_flight"])
def test_the_camera_frames_the_mission_from_behind_the_start(name):
    s = load_scenario(name, [])
    camera, target = replay_camera_pose(s)
    start = np.append(s.vehicle.initial_position[:2], 0.0)
    assert camera[2] > 2.0                                   # above
    back = camera[:2] - target[:2]
    if np.linalg.norm(start[:2] - target[:2]) > 0.5:         # behind the start, seen from
        along = (start[:2] - target[:2]) @ back / np.linalg.norm(back)   # the target
        assert along > 0 and np.linalg.norm(back) > along
    # every point of the mission inside the 75 deg vertical field of view, and the pad too
    view = (target - camera) / np.linalg.norm(target - camera)
    points = np.column_stack([mission_area(s), np.zeros(len(mission_area(s)))])
    for p in np.vstack([points, s.pad.position]):
        ray = (p - camera) / np.linalg.norm(p - camera)
        assert np.degrees(np.arccos(np.clip(ray @ view, -1, 1))) < 37.5 * 0.8


def test_the_walls_move_to_their_own_path():
    from vioquad_drake.stack.build import build_diagram
    meshcat = Meshcat(MeshcatParams(host="127.0.0.1"))
    s = load_scenario("hover", [])
    built = build_diagram(s, meshcat=meshcat)
    original, _, _ = walls_geometry(built.systems["vehicle"].scene_graph)
    simulator = Simulator(built.diagram)
    simulator.Initialize()
    assert meshcat.HasPath(WALLS_PATH) and not meshcat.HasPath(original)
    assert meshcat.HasPath("/drake/visual/quadrotor/base_link")    # the rest stays
    # initialising again (a second run) moves them again
    simulator.get_mutable_context().SetTime(0.0)
    simulator.Initialize()
    assert meshcat.HasPath(WALLS_PATH) and not meshcat.HasPath(original)
