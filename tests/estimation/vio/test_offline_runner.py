"""The offline runner (vio_offline.py, `vioquad vio`) replays the online estimate exactly."""

import numpy as np
import pytest

from vioquad_drake.estimation.vio.trajectory_metrics import read_tum
from vioquad_drake.outputs.sim_clock import SIM_EPOCH_NS

slow = pytest.mark.slow


@slow
def test_offline_replay_reproduces_the_online_estimate(vio_flight, offline):
    (t, p, q), _ = offline
    t_on, p_on, q_on = read_tum(vio_flight.run / "vio_frames.tum")
    assert len(t_on) == len(t)
    # the dataset's clock is the run's from the fixed epoch (as a float, to ~0.24 us)
    np.testing.assert_allclose(t - SIM_EPOCH_NS * 1e-9, t_on, atol=5e-7)
    np.testing.assert_allclose(p, p_on, atol=1e-6)
    np.testing.assert_allclose(q, q_on, atol=1e-6)
