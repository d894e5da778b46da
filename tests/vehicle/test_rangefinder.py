"""The downward rangefinder against geometry: level at height h it reads h, tilted by theta
h / cos(theta), over the pad h minus the pad's top (a yawed pad where its square is), the side of
a raised pad where the beam meets it; out of range or too tilted it is invalid; the footprint
straddling the pad's edge drops returns at the configured rate and never in the pad's middle;
the noise has std a + b h and a seed gives the same noise again."""

import dataclasses
import math

import numpy as np
import pytest

from vioquad_drake.config.loader import ScenarioError
from vioquad_drake.config.scenario import RangefinderConfig
from vioquad_drake.vehicle.rangefinder import (NOISE_SIZE, Rangefinder, beam_hit, measure,
                                               pad_frame)

from tests.vehicle.altitude_sensor_rig import pad_at, sensor_series, state_at

QUIET = [0.0, 0.0, 0.0]          # no noise; uniform draws of 0.5: no dropout at a 0.01 rate
FAR_PAD = pad_at((20.0, 20.0, 0.0))
CLEAN = RangefinderConfig(dropout_fraction=0.0)


def reading(position, rpy=(0.0, 0.0, 0.0), pad=FAR_PAD, config=CLEAN, noise=QUIET, size=1.0):
    return measure(state_at(position, rpy), pad, noise, config, size)


def test_level_over_the_ground_reads_the_height():
    for h in (0.3, 1.0, 2.5, 7.5):
        assert reading([1.0, -2.0, h]) == pytest.approx((h, 1.0))


@pytest.mark.parametrize("theta_deg", [10.0, 20.0, 29.0])
def test_tilted_by_theta_reads_h_over_cos_theta_whichever_axis(theta_deg):
    theta, h = math.radians(theta_deg), 1.7
    for rpy in ((theta, 0.0, 0.4), (0.0, -theta, 2.0)):
        assert reading([0.0, 0.0, h], rpy) == pytest.approx((h / math.cos(theta), 1.0))


def test_over_a_raised_yawed_pad_reads_the_height_above_its_top():
    pad = pad_at((4.0, 4.0, 0.25), yaw=math.pi / 4)      # a diamond: corners 0.707 m out
    # 0.65 m out along W x: inside the yawed square (outside an unyawed one)
    assert reading([4.65, 4.0, 1.5], pad=pad) == pytest.approx((1.25, 1.0))
    assert reading([4.0, 4.0, 1.5], pad=pad) == pytest.approx((1.25, 1.0))
    # 0.65 m out along the diagonal of W: beyond the diamond's side, over the ground
    assert reading([4.46, 4.46, 1.5], pad=pad) == pytest.approx((1.5, 1.0))


def test_a_beam_passing_a_raised_pad_meets_its_side():
    # The pad's top at 0.5 m, its edge at x = 0.5; the vehicle at x = 1, z = 1, its beam 30 deg
    # towards -x: the ground point x = 0.42 is under the pad, the top's z = 0.5 is met at
    # x = 0.71, beyond it: the beam meets the side x = 0.5 after 0.5 / sin 30 = 1 m.
    p_WA, R_WA = pad_frame(pad_at((0.0, 0.0, 0.5)))
    d = np.array([-math.sin(math.radians(30.0)), 0.0, -math.cos(math.radians(30.0))])
    t, edge = beam_hit([1.0, 0.0, 1.0], d, p_WA, R_WA, 1.0)
    assert t == pytest.approx(1.0)
    assert edge == pytest.approx(0.0, abs=1e-9)


def test_out_of_range_too_tilted_or_upward_is_invalid_with_range_zero():
    assert reading([0.0, 0.0, 8.5]) == (0.0, 0.0)              # beyond max_range 8 m
    assert reading([0.0, 0.0, 0.05]) == (0.0, 0.0)             # under min_range 0.1 m
    assert reading([0.0, 0.0, 7.9])[1] == 1.0
    # level at 7 m but tilted 25 deg: 7.72 m, in range; at 31 deg beyond max_tilt 30 deg
    assert reading([0.0, 0.0, 7.0], (math.radians(25.0), 0.0, 0.0))[1] == 1.0
    assert reading([0.0, 0.0, 1.0], (math.radians(31.0), 0.0, 0.0)) == (0.0, 0.0)
    assert reading([0.0, 0.0, 1.0], (math.pi, 0.0, 0.0)) == (0.0, 0.0)   # upside down
    # tilted 25 deg at 7.5 m: 8.28 m along the beam, beyond max_range
    assert reading([0.0, 0.0, 7.5], (math.radians(25.0), 0.0, 0.0)) == (0.0, 0.0)


def drop_rate(position, config, pad, n=4000, seed=0):
    rng = np.random.default_rng(seed)
    valid = [reading(position, pad=pad, config=config, noise=rng.standard_normal(3))[1]
             for _ in range(n)]
    return 1.0 - float(np.mean(valid))


def test_edge_dropouts_at_the_configured_rate_and_never_in_the_middle():
    config = dataclasses.replace(CLEAN, edge_dropout_probability=0.3)
    pad = pad_at((0.0, 0.0, 0.0), yaw=0.3)
    p_WA, R_WA = pad_frame(pad)
    h = 2.0
    footprint = h * math.tan(config.beam_half_angle)              # 3.5 cm at 2 m
    for offset in (-0.5 * footprint, 0.5 * footprint):            # just inside, just outside
        p = p_WA + R_WA @ [0.5 + offset, 0.0, 0.0]
        rate = drop_rate([p[0], p[1], h], config, pad)
        # binomial std sqrt(0.3 * 0.7 / 4000) = 0.007
        assert rate == pytest.approx(0.3, abs=0.03), offset
    for x_A in (0.0, 0.3, 0.5 - 2 * footprint, 0.5 + 2 * footprint):
        p = p_WA + R_WA @ [x_A, 0.1, 0.0]
        assert drop_rate([p[0], p[1], h], config, pad, n=500) == 0.0, x_A


def test_random_dropouts_at_the_configured_fraction():
    config = RangefinderConfig(dropout_fraction=0.1)
    assert drop_rate([3.0, 3.0, 1.0], config, FAR_PAD) == pytest.approx(0.1, abs=0.02)


def rangefinder_series(config, position, seed, duration, pad=FAR_PAD):
    return sensor_series(Rangefinder(config, 1.0), "rangefinder", NOISE_SIZE, config.rate_hz,
                         position, pad, seed, duration)[1]


def test_the_noise_std_is_a_plus_b_range_and_reproducible_with_a_seed():
    config = RangefinderConfig(rate_hz=50.0)
    h = 3.0
    y = rangefinder_series(config, [1.0, 1.0, h], seed=5, duration=20.0)
    valid = y[y[:, 1] == 1.0, 0]
    assert 0.97 * len(y) < len(valid) < len(y)                # dropout_fraction 0.01
    sigma = config.noise_std + config.noise_per_metre * h
    assert abs(valid.mean() - h) < 4 * sigma / np.sqrt(len(valid))
    assert valid.std(ddof=1) == pytest.approx(sigma, rel=0.1)
    assert np.all(y[y[:, 1] == 0.0, 0] == 0.0)
    np.testing.assert_array_equal(rangefinder_series(config, [1.0, 1.0, h], 5, 1.0), y[:50])
    assert not np.allclose(rangefinder_series(config, [1.0, 1.0, h], 6, 1.0), y[:50])


def test_min_range_above_max_range_is_refused_naming_the_key():
    with pytest.raises(ScenarioError, match="sensors.rangefinder.min_range"):
        Rangefinder(RangefinderConfig(min_range=9.0, max_range=8.0), 1.0)
