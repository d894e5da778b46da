"""The wind-hover bench's settled error on a synthetic log with the answer known by hand."""

import numpy as np
import pytest

from vioquad_drake.bench.wind_hover import SETTLED_S, settled_error
from vioquad_drake.core.port_types import mode_code


def test_settled_error_is_over_the_last_seconds_of_the_hover_only():
    t = np.arange(0.0, 30.0, 0.01)
    modes = np.full((len(t), 1), mode_code("takeoff"))
    modes[(t >= 5.0) & (t < 25.0)] = mode_code("hover")
    modes[t >= 25.0] = mode_code("landing")
    X = np.zeros((len(t), 13))
    X[:, 0] = np.where(t < 19.5, 1.0, 0.03)              # a 1 m transient before the window
    X[:, 1] = 0.04
    X[:, 2] = 1.5 - 0.01
    X[t >= 25.0, 0] = 2.0                                # and a large error after it
    ref = np.zeros((len(t), 15))
    ref[:, 3] = 1.5
    log = {"mode_t": t, "mode": modes, "true_state_t": t, "true_state": X,
           "reference_t": t, "reference": ref}
    e = settled_error(log)
    assert SETTLED_S == 5.0
    assert e["horizontal_mean_m"] == pytest.approx(0.05, abs=1e-9)
    assert e["horizontal_max_m"] == pytest.approx(0.05, abs=1e-9)
    assert e["vertical_mean_m"] == pytest.approx(0.01, abs=1e-9)
    assert e["mean_offset_m"] == pytest.approx([0.03, 0.04, -0.01], abs=1e-9)


def test_a_log_without_a_hover_says_so():
    t = np.arange(0.0, 1.0, 0.1)
    log = {"mode_t": t, "mode": np.full((len(t), 1), mode_code("takeoff"))}
    assert settled_error(log) == {"error": "never hovered"}
