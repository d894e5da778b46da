"""The three ATEs on trajectories moved by known transforms, and TUM stamps written exactly."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from vioquad_drake.estimation.vio.trajectory_metrics import (align_position_yaw, ate_rmse,
                                                             read_tum, write_tum)


@pytest.fixture
def truth():
    """A 3D lawnmower-like path with height changes (no alignment is degenerate on it)."""
    t = np.linspace(0, 20, 400)
    return np.column_stack([np.cos(0.3 * t) * t * 0.2, np.sin(0.5 * t) * 2.0, 1 + 0.3 * np.sin(t)])


def moved(p, yaw=0.0, roll=0.0, offset=(0.0, 0.0, 0.0)):
    R = Rotation.from_euler("zx", [yaw, roll]).as_matrix()
    return p @ R.T + np.asarray(offset)


def test_a_yaw_and_a_shift_are_undone_by_both_alignments(truth):
    estimate = moved(truth, yaw=0.4, offset=(1.0, -2.0, 0.3))
    R, t = align_position_yaw(estimate, truth)
    np.testing.assert_allclose(estimate @ R.T + t, truth, atol=1e-12)
    ate = ate_rmse(estimate, truth)
    assert ate["vio_ate_se3_rmse_m"] < 1e-12 and ate["vio_ate_posyaw_rmse_m"] < 1e-12
    assert ate["vio_ate_rmse_m"] > 1.0


def test_a_tilt_is_undone_by_se3_only(truth):
    """Roll is observable for VIO: the 4-DoF alignment must not absorb it."""
    estimate = moved(truth, yaw=0.2, roll=0.1)
    ate = ate_rmse(estimate, truth)
    assert ate["vio_ate_se3_rmse_m"] < 1e-12
    assert ate["vio_ate_posyaw_rmse_m"] > 0.05


def test_with_noise_the_alignments_order_their_errors(truth):
    rng = np.random.default_rng(4)
    estimate = moved(truth, yaw=-0.3, roll=0.02, offset=(0.5, 0.1, 0.0))
    estimate += rng.normal(0.0, 0.01, truth.shape)
    ate = ate_rmse(estimate, truth)
    assert ate["vio_ate_se3_rmse_m"] <= ate["vio_ate_posyaw_rmse_m"] <= ate["vio_ate_rmse_m"]
    assert ate["vio_ate_se3_rmse_m"] == pytest.approx(0.01 * np.sqrt(3), rel=0.1)


def test_tum_stamps_in_nanoseconds_are_written_exactly(tmp_path):
    stamps = np.array([1403636579763555584, 1700000000033333333], dtype=np.int64)
    p = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
    q = np.array([[1.0, 0, 0, 0], [0.0, 0, 0, 1]])
    write_tum(tmp_path / "t.tum", stamps, p, q)
    lines = [line.split() for line in (tmp_path / "t.tum").read_text().splitlines()
             if not line.startswith("#")]
    assert [line[0] for line in lines] == ["1403636579.763555584", "1700000000.033333333"]
    t, p_back, q_back = read_tum(tmp_path / "t.tum")
    np.testing.assert_allclose(p_back, p)
    np.testing.assert_allclose(q_back, q)
