"""The wall-time summary of bench.json and `vioquad vio`'s report: seconds in, milliseconds out."""

import numpy as np
import pytest

from vioquad_drake.core.timing_stats import timing_stats


def test_quantiles_of_a_known_sample_in_milliseconds():
    samples_s = np.arange(1, 101) * 1e-3          # 1, 2, ..., 100 ms, shuffled
    stats = timing_stats(np.random.default_rng(0).permutation(samples_s))
    assert stats["n"] == 100
    assert stats["median"] == pytest.approx(50.5)
    # Linear interpolation between order statistics: rank 0.95 * 99 = 94.05 -> 95.05 ms.
    assert stats["p95"] == pytest.approx(95.05)
    assert stats["p99"] == pytest.approx(99.01)
