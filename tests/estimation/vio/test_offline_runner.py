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
    # A frame captured in the run's last IMU period (the one at the end, an ulp before it) is
    # in the recording, but the run ended before an IMU sample after it came in, which the
    # online estimator waits for; offline, the end of the data processes it (flush).
    assert len(t) - len(t_on) in (0, 1)
    if len(t) > len(t_on):
        assert t[-1] - SIM_EPOCH_NS * 1e-9 > vio_flight.summary["sim_time_s"] - 0.006
    t, p, q = t[:len(t_on)], p[:len(t_on)], q[:len(t_on)]
    # the dataset's clock is the run's from the fixed epoch (as a float, to ~0.24 us)
    np.testing.assert_allclose(t - SIM_EPOCH_NS * 1e-9, t_on, atol=5e-7)
    np.testing.assert_allclose(p, p_on, atol=1e-6)
    np.testing.assert_allclose(q, q_on, atol=1e-6)
