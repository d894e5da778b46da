"""The VIO estimator's initialisation (vio_estimator.py) on the session's rendered flight:
from the IMU alone at rest, before the take-off, accurate through it."""

import numpy as np
import pytest

from vioquad_drake.core.rotations import quat_to_rotation
from vioquad_drake.estimation.vio.trajectory_metrics import read_tum

slow = pytest.mark.slow


@slow
def test_initialisation_from_imu_alone_at_rest_then_take_off(vio_flight):
    """The vehicle rests 1 s on the ground, then takes off: the VIO initialises from the IMU
    at rest (its first frame after 0.5 s of stillness), before the take-off, and is accurate
    through it."""
    t_frames, _, _ = read_tum(vio_flight.run / "vio_frames.tum")
    takeoff = next(t for t, m in vio_flight.summary["modes"] if m == "takeoff")
    assert 0.5 <= t_frames[0] < takeoff
    t, x = vio_flight.log["state_estimate_t"], vio_flight.log["state_estimate"]
    tt, xt = vio_flight.log["true_state_t"], vio_flight.log["true_state"]
    window = (t >= t_frames[0]) & (t <= takeoff + 3.0)      # rest, lift-off and the climb
    truth = np.column_stack([np.interp(t[window], tt, xt[:, i]) for i in range(10)])
    assert np.max(np.linalg.norm(x[window, 0:3] - truth[:, 0:3], axis=1)) < 0.02
    R, R_true = quat_to_rotation(x[window, 6:10]), quat_to_rotation(
        truth[:, 6:10] / np.linalg.norm(truth[:, 6:10], axis=1, keepdims=True))
    cos = (np.einsum("nij,nij->n", R, R_true) - 1) / 2
    assert np.degrees(np.max(np.arccos(np.clip(cos, -1, 1)))) < 0.5
