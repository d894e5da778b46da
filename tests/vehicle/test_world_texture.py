"""The world gives the stereo pair texture everywhere it looks: >= 150 Shi-Tomasi corners in
every stereo image along the default search lawnmower (from the take-off at the origin,
lines at y = 0..4 along x in [0, 4], z = 1.5 m) and during a landing descent onto the pad;
the committed assets are what tools/make_world_textures.py writes."""

import math
import subprocess
import sys

import cv2
import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw

from vioquad_drake.config.scenario import Scenario
from vioquad_drake.core.paths import MODELS_DIR, TOOLS_DIR
from vioquad_drake.vehicle.render_rig import RenderRig
from vioquad_drake.vehicle.world import pad_pose

MIN_CORNERS = 150


@pytest.fixture(scope="module")
def rig():
    scenario = Scenario()
    scenario.sensors.down_camera_enabled = False
    scenario.sensors.imu.enabled = False
    return RenderRig(scenario.vehicle, scenario.world, scenario.pad, scenario.sensors)


def corners(grey) -> int:
    found = cv2.goodFeaturesToTrack(grey, 500, 0.01, 10)
    return 0 if found is None else len(found)


def search_poses():
    """Take-off at the origin, then the five lines sampled every 2 m, facing along the line
    and across it (the planner's yaw is not fixed here), and the turns between lines."""
    s = Scenario().search
    poses = [((0.0, 0.0, z), yaw) for z in (0.1, 0.8) for yaw in (0.0, math.pi / 2)]
    for i, y in enumerate(s.y_lines):
        heading = 0.0 if i % 2 == 0 else math.pi
        for x in np.linspace(s.x_range[0], s.x_range[1], 3):
            for yaw in (heading, heading + math.pi / 2):
                poses.append(((float(x), float(y), s.altitude), yaw))
        x_end = s.x_range[1] if i % 2 == 0 else s.x_range[0]
        poses.append(((x_end, y + 0.5, s.altitude), math.pi / 2))
    return poses


def landing_poses():
    """A descent from a search line onto the pad, yawed to the pad's yaw, down to touchdown."""
    X_WA = pad_pose(Scenario().pad)
    start = np.array([2.5, 3.0, 1.5])
    end = X_WA.translation() + [0.0, 0.0, 0.1]
    yaw = Scenario().pad.yaw
    return [(tuple(start + s * (end - start)), yaw) for s in np.linspace(0.0, 1.0, 6)]


@pytest.mark.parametrize("phase", ["search", "landing"])
def test_every_stereo_image_has_corners(rig, phase):
    poses = search_poses() if phase == "search" else landing_poses()
    worst = (10**9, None)
    for position, yaw in poses:
        X_WB = RigidTransform(RollPitchYaw(0.0, 0.0, yaw), position)
        for camera in ("stereo_left", "stereo_right"):
            n = corners(rig.grey(camera, X_WB))
            worst = min(worst, (n, (camera, position, round(yaw, 2))))
    assert worst[0] >= MIN_CORNERS, f"only {worst[0]} corners at {worst[1]}"


def test_an_untextured_world_would_fail_the_check():
    """The criterion is not trivially met: the plain ground gives far fewer corners."""
    scenario = Scenario()
    scenario.world.textured = False
    scenario.world.obstacles = False
    scenario.sensors.down_camera_enabled = False
    scenario.sensors.imu.enabled = False
    plain = RenderRig(scenario.vehicle, scenario.world, scenario.pad, scenario.sensors)
    X_WB = RigidTransform(RollPitchYaw(0.0, 0.0, 0.0), [2.0, 2.0, 1.5])
    assert corners(plain.grey("stereo_left", X_WB)) < MIN_CORNERS


def test_committed_world_assets_are_the_tools_output(tmp_path):
    subprocess.run([sys.executable, str(TOOLS_DIR / "make_world_textures.py"),
                    "--out", str(tmp_path)], check=True, capture_output=True)
    for name in ("world.sdf", "obstacles.sdf", "ground.obj", "walls.obj", "obstacles.obj"):
        assert (tmp_path / name).read_text() == (MODELS_DIR / "world" / name).read_text(), name
    for name in ("ground.png", "walls.png", "obstacles.png"):
        made = cv2.imread(str(tmp_path / name))
        committed = cv2.imread(str(MODELS_DIR / "world" / name))
        assert made.shape == committed.shape
        np.testing.assert_array_equal(made, committed)
