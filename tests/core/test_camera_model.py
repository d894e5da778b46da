"""The pure camera model: projection against Drake's RotationMatrix and a hand-computed case."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix

from vioquad_drake.config.scenario import Scenario
from vioquad_drake.core.camera_model import CameraIntrinsics, CameraModel, down_camera_mount


@pytest.fixture
def down():
    return CameraModel.from_camera_config(Scenario().sensors.down_camera)


def test_default_intrinsics_are_designs(down):
    k = down.intrinsics
    assert (k.width, k.height, k.fx, k.fy, k.cx, k.cy) == (640, 480, 317.07, 317.07, 319.5, 239.5)
    ax, ay = k.half_angles()
    assert ax == pytest.approx(0.79, abs=0.001) and ay == pytest.approx(0.648, abs=0.001)


def test_mount_is_designs_R_BC(down):
    expected = np.array([[0, -1, 0], [-1, 0, 0], [0, 0, -1]])
    np.testing.assert_allclose(down.R_BC, expected, atol=1e-12)
    np.testing.assert_allclose(down.p_BC, [0, 0, -0.05], atol=1e-12)
    np.testing.assert_allclose(down_camera_mount().rotation().matrix(), expected, atol=1e-12)


def test_hand_computed_level_hover(down):
    # Level, yaw 0, body at 2.05 m: camera at 2.0 m looking straight down.
    X_WB = RigidTransform([0.0, 0.0, 2.05])
    # A point 0.5 m ahead (+x world = body forward = image up) and 0.2 m left (+y = image left).
    u, v, depth = down.project([0.5, 0.2, 0.0], X_WB)
    assert depth == pytest.approx(2.0)
    assert u == pytest.approx(319.5 - 317.07 * 0.2 / 2.0)
    assert v == pytest.approx(239.5 - 317.07 * 0.5 / 2.0)


def test_projection_against_drake_transforms(down):
    rng = np.random.default_rng(0)
    for _ in range(20):
        X_WB = RigidTransform(RollPitchYaw(rng.uniform(-0.4, 0.4, 3)), rng.uniform(-2, 2, 3)
                              + [0, 0, 3.0])
        p_W = rng.uniform(-1, 1, 3)
        X_WC = X_WB @ down.X_BC
        p_C = X_WC.inverse() @ p_W
        u, v, depth = down.project(p_W, X_WB)
        assert depth == pytest.approx(p_C[2])
        assert u == pytest.approx(317.07 * p_C[0] / p_C[2] + 319.5)
        assert v == pytest.approx(317.07 * p_C[1] / p_C[2] + 239.5)


def test_vectorised_over_poses_and_in_image(down):
    positions = np.array([[0, 0, 1.05], [0, 0, 1.05], [3.0, 0, 1.05]])
    R = np.stack([np.eye(3), RotationMatrix(RollPitchYaw(0, np.pi, 0)).matrix(), np.eye(3)])
    uv, depth = down.project_many(np.zeros(3), positions, R)
    inside = down.in_image(uv, depth)
    assert inside.tolist() == [True, False, False]    # centre; upside down; far off to the side
    assert depth[1] < 0 and np.all(np.isnan(uv[1]))
    np.testing.assert_allclose(uv[0], [319.5, 239.5])
    # The image border is at -0.5 and width - 0.5.
    assert down.in_image(np.array([-0.5, 0.0]), 1.0) and not down.in_image(np.array([-0.51, 0.0]), 1.0)
    assert down.in_image(np.array([639.5, 479.5]), 1.0)
    assert not down.in_image(np.array([639.6, 100.0]), 1.0)


def test_intrinsics_from_fov_config():
    from pydrake.systems.sensors import CameraConfig
    config = CameraConfig(width=752, height=480, focal=CameraConfig.FovDegrees(x=80.0))
    k = CameraIntrinsics.from_camera_config(config)
    assert k.fx == pytest.approx(376 / np.tan(np.radians(40)))
    assert (k.cx, k.cy) == (375.5, 239.5)
