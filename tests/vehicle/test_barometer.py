"""The barometer against the statistics of its error model: a level vehicle at height h reads h
with the configured white-noise std, the offset's variance grows as drift^2 t (a random walk),
the ground effect reads low only near the surface, and a seed gives the same noise again."""

import dataclasses

import numpy as np
import pytest

from vioquad_drake.config.scenario import BarometerConfig
from vioquad_drake.vehicle.barometer import (NOISE_SIZE, Barometer, baro_sample,
                                             ground_effect_error, walk_step_std)

from tests.vehicle.altitude_sensor_rig import pad_at, sensor_series


def baro_series(config, position, seed, duration, pad=None, pad_size=1.0):
    """The barometer's samples (n, 2) over `duration` s for a vehicle held at `position`."""
    return sensor_series(Barometer(config, pad_size), "barometer", NOISE_SIZE, config.rate_hz,
                         position, pad_at((10.0, 10.0, 0.0)) if pad is None else pad, seed,
                         duration)


def test_level_at_height_h_reads_h_with_the_white_noise_std():
    config = BarometerConfig(drift=0.0)
    before, y = baro_series(config, [1.0, 2.0, 3.0], seed=4, duration=20.0)
    assert before[1] == 0.0                       # nothing measured yet
    assert np.all(y[:, 1] == 1.0)
    n = len(y)
    assert n == 1000
    assert abs(y[:, 0].mean() - 3.0) < 4 * config.noise_std / np.sqrt(n)
    # the sample std of n normals: relative error about 1/sqrt(2n) = 2.2 %
    assert y[:, 0].std(ddof=1) == pytest.approx(config.noise_std, rel=0.1)


def test_the_drift_is_a_random_walk_its_variance_linear_in_time():
    drift, rate = 0.05, 50.0
    walk = walk_step_std(drift, rate)
    rng = np.random.default_rng(0)
    walkers = 4000
    offset = np.zeros(walkers)
    variances = {}
    for k in range(1, int(100 * rate) + 1):
        noise = rng.standard_normal((walkers, 2))
        _, offset = baro_sample(np.zeros(walkers), offset, noise, 0.0, walk)
        if k in (int(10 * rate), int(40 * rate), int(100 * rate)):
            variances[k / rate] = offset.var()
    for t, var in variances.items():
        # the variance estimate of 4000 normals: relative std sqrt(2 / 4000) = 2.2 %
        assert var == pytest.approx(drift ** 2 * t, rel=0.1), t


def test_the_same_seed_gives_the_same_noise_another_seed_other_noise():
    config = BarometerConfig()
    _, a = baro_series(config, [0.0, 0.0, 1.5], seed=11, duration=1.0)
    _, b = baro_series(config, [0.0, 0.0, 1.5], seed=11, duration=1.0)
    _, c = baro_series(config, [0.0, 0.0, 1.5], seed=12, duration=1.0)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a[:, 0], c[:, 0])


def test_ground_effect_reads_low_near_the_surface_and_is_off_by_default():
    assert not BarometerConfig().ground_effect
    assert ground_effect_error(0.0, BarometerConfig()) == 0.0
    config = BarometerConfig(ground_effect=True, ground_effect_height=0.5, ground_effect_max=0.3)
    assert ground_effect_error(0.0, config) == pytest.approx(-0.3)
    assert ground_effect_error(0.25, config) == pytest.approx(-0.3 * 0.25)
    assert ground_effect_error(0.5, config) == 0.0
    assert ground_effect_error(3.0, config) == 0.0
    heights = np.linspace(0.0, 0.5, 11)
    errors = [ground_effect_error(h, config) for h in heights]
    assert np.all(np.diff(errors) > 0)             # weaker the higher the rotors


def test_ground_effect_is_measured_from_the_pad_top_over_a_raised_pad():
    config = dataclasses.replace(BarometerConfig(drift=0.0, noise_std=0.0), ground_effect=True)
    pad = pad_at((0.0, 0.0, 0.4), yaw=0.7)
    # 0.6 m over the ground but 0.2 m over the pad's top: the wash reaches the baro
    _, over_pad = baro_series(config, [0.1, -0.1, 0.6], 0, 0.1, pad=pad)
    _, beside = baro_series(config, [3.0, 0.0, 0.6], 0, 0.1, pad=pad)
    expected = 0.6 + ground_effect_error(0.2, config)
    np.testing.assert_allclose(over_pad[:, 0], expected)
    np.testing.assert_allclose(beside[:, 0], 0.6)
