"""The pad filters against closed forms: exponential smoothing (rate-aware), constant-velocity
Kalman filter."""

import math

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw

from vioquad_drake.config.scenario import PadEstimatorConfig
from vioquad_drake.estimation.pad.pad_filter import (ExponentialPadFilter, KalmanPadFilter,
                                                     NoFilter, make_filter)


def pose(p, yaw=0.0):
    return RigidTransform(RollPitchYaw(0.0, 0.0, yaw), p)


def cov(pos_std=0.01, rot_std=0.01):
    return np.diag([rot_std**2] * 3 + [pos_std**2] * 3)


def test_exponential_step_response_is_the_thesis_recursion():
    """s = a x + (1 - a) s per 30 Hz frame: after n frames of x1 from s = x0 the estimate is
    x1 + (x0 - x1)(1 - a)^n, in position and in yaw."""
    a = 0.01
    f = ExponentialPadFilter(alpha=a)
    f.update(0.0, pose([1.0, 2.0, 0.0], 0.0), cov())
    for n in range(1, 91):
        f.update(n / 30.0, pose([2.0, 2.0, 0.5], 0.4), cov())
    X, v, _, t = f.estimate()
    k = (1 - a) ** 90
    np.testing.assert_allclose(X.translation(), [2.0 - k, 2.0, 0.5 - 0.5 * k], atol=1e-9)
    assert RollPitchYaw(X.rotation()).yaw_angle() == pytest.approx(0.4 * (1 - k), abs=1e-9)
    assert t == pytest.approx(3.0) and np.all(v == 0.0)


def test_exponential_is_rate_aware_with_dropped_frames():
    """Every other frame dropped: each update weighs (1 - (1 - a)^2), so after the same time
    the estimate equals the one at 30 Hz; gaps longer than max_gap count as max_gap."""
    a = 0.05
    full, half = ExponentialPadFilter(a), ExponentialPadFilter(a)
    for f in (full, half):
        f.update(0.0, pose([0.0, 0.0, 0.0]), cov())
    for n in range(1, 61):
        full.update(n / 30.0, pose([1.0, 0.0, 0.0]), cov())
        if n % 2 == 0:
            half.update(n / 30.0, pose([1.0, 0.0, 0.0]), cov())
    np.testing.assert_allclose(half.estimate()[0].translation(), full.estimate()[0].translation(),
                               atol=1e-12)
    np.testing.assert_allclose(full.estimate()[0].translation()[0], 1 - (1 - a) ** 60)
    gap = ExponentialPadFilter(a, max_gap=0.5)
    gap.update(0.0, pose([0.0, 0.0, 0.0]), cov())
    gap.update(5.0, pose([1.0, 0.0, 0.0]), cov())       # 5 s unseen: counts as 15 frames
    assert gap.estimate()[0].translation()[0] == pytest.approx(1 - (1 - a) ** 15)
    assert gap.update(4.0, pose([9.0, 0.0, 0.0]), cov()) is False   # older than the estimate


def test_exponential_covariance_is_the_average_of_measurements():
    f = ExponentialPadFilter(0.2)
    f.update(0.0, pose([0, 0, 0]), cov(0.02))
    f.update(1 / 30, pose([0, 0, 0]), cov(0.01))
    expected = 0.2 * 0.01**2 + 0.8 * 0.02**2
    assert f.estimate()[2][3, 3] == pytest.approx(expected)


def test_kalman_tracks_a_pad_moving_at_half_a_metre_per_second():
    """Pad at 0.5 m/s, 1 cm measurement noise at 30 Hz, filter started at rest: position error
    < 5 cm and speed error < 0.1 m/s after 2 s; its velocity is what PadEstimate extrapolates."""
    rng = np.random.default_rng(0)
    v_true = np.array([0.5 * math.cos(0.7), 0.5 * math.sin(0.7), 0.0])
    f = KalmanPadFilter(accel_std=0.5)
    errors = []
    for n in range(0, 91):
        t = n / 30.0
        p = np.array([4.0, 4.0, 0.1]) + v_true * t
        f.update(t, pose(p + rng.normal(0.0, 0.01, 3), 1.2), cov(0.01))
        X, v, c, _ = f.estimate()
        errors.append((t, np.linalg.norm(X.translation() - p), np.linalg.norm(v - v_true)))
    late = [e for e in errors if e[0] >= 2.0]
    assert max(e[1] for e in late) < 0.05
    assert max(e[2] for e in late) < 0.1
    assert errors[0][2] == pytest.approx(0.5)            # it did start at rest
    # Exact constant-velocity data: the velocity converges to the truth.
    g = KalmanPadFilter(accel_std=0.5)
    for n in range(0, 120):
        g.update(n / 30.0, pose(v_true * n / 30.0), cov(0.005))
    np.testing.assert_allclose(g.estimate()[1], v_true, atol=2e-3)


def test_kalman_prediction_grows_the_covariance_and_keeps_the_velocity():
    f = KalmanPadFilter(accel_std=1.0)
    for n in range(30):
        f.update(n / 30.0, pose([0.1 * n / 30.0, 0.0, 0.0]), cov(0.01))
    before = f.estimate()
    f.predict(2.0)
    after = f.estimate()
    assert after[2][3, 3] > before[2][3, 3]
    dt = 2.0 - before[3]
    np.testing.assert_allclose(after[0].translation(), before[0].translation() + dt * before[1])


def test_no_filter_and_factory():
    f = NoFilter()
    f.update(0.0, pose([1, 2, 3]), cov())
    f.update(0.1, pose([4, 5, 6]), cov())
    np.testing.assert_allclose(f.estimate()[0].translation(), [4, 5, 6])
    config = PadEstimatorConfig()
    assert isinstance(make_filter(config), ExponentialPadFilter)
    config.filter = "kalman"
    assert isinstance(make_filter(config), KalmanPadFilter)
    config.filter = "median"
    with pytest.raises(ValueError, match="pad_estimator.filter"):
        make_filter(config)
