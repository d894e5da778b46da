"""GtsamVio's vision-IMU consistency test (estimation/vio/consistency.py): the innovation's
geometry, its false-alarm and detection behaviour on noise of the stated sigma, and the whole
estimator on exact synthetic geometry with an IMU bias step at the issue's limits (gyro 0.03
rad/s, accelerometer 0.15 m/s^2): absorbed with the adaptation, diverging and flagged before
0.3 m of error without it."""

import dataclasses

import numpy as np
import pytest

from vioquad_drake.core.rotations import rot_exp
from vioquad_drake.estimation.vio.consistency import (ConsistencyMonitor, ConsistencyParams,
                                                      motion_innovation)
from vioquad_drake.estimation.vio.vio_estimator import VioParams

from tests.estimation.vio.test_vio_backend import make_estimator
from tests.vio_synthetic import lawnmower_flight, run_estimator, truth_at

STEP = np.array([0.15, 0.0, -0.1, 0.03, -0.01, 0.0])     # [accel, gyro]: |gyro| 0.032


def pose(R, p):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, p
    return T


def test_innovation_is_the_rotation_vision_sees_beyond_the_prediction():
    rng = np.random.default_rng(0)
    T_IL = pose(rot_exp([1.2, -0.3, 0.4]), [0.1, 0.02, -0.03])
    T_kf_cur = pose(rot_exp([0.05, 0.1, -0.2]), [0.3, -0.1, 0.05])     # IMU motion, predicted
    for _ in range(5):
        extra = rng.normal(0, 0.01, 3)           # an IMU-frame rotation the IMU did not see
        # the true motion: the predicted one followed by `extra` about the current IMU frame
        T_true = T_kf_cur @ pose(rot_exp(extra), np.zeros(3))
        T_L = np.linalg.inv(T_IL) @ T_true @ T_IL                     # camera kf -> cur
        dtheta, dp = motion_innovation(T_kf_cur, np.linalg.inv(T_L), T_IL)
        # a pure rotation of the IMU frame moves the camera too (lever arm): compare rotations
        np.testing.assert_allclose(dtheta, extra, atol=1e-9)
    dtheta, dp = motion_innovation(T_kf_cur, np.linalg.inv(np.linalg.inv(T_IL) @ T_kf_cur @ T_IL),
                                   T_IL)
    np.testing.assert_allclose(np.concatenate([dtheta, dp]), 0.0, atol=1e-12)


def keyframes(monitor, n, bias=np.zeros(3), dt=0.3, t0=0.0, seed=0):
    """Feed n keyframes of innovations: noise at the params' sigmas plus a gyro bias error."""
    rng = np.random.default_rng(seed)
    p = monitor.p
    jumps = []
    for i in range(n):
        t = t0 + (i + 1) * dt
        d = rng.normal(0, p.rotation_sigma_rad, 3) + np.asarray(bias) * dt
        if monitor.keyframe(t, (d, rng.normal(0, p.translation_sigma_m, 3)), 0.8):
            jumps.append(t)
    return jumps


def test_noise_alone_rarely_looks_like_a_jump_and_never_like_divergence():
    monitor = ConsistencyMonitor()
    jumps = keyframes(monitor, 5000)
    # chi-square(6) at 0.999 per window: about 5 windows in 5000 on pure noise
    assert len(jumps) <= 20
    assert monitor.healthy


@pytest.mark.parametrize("gyro_step, within_s", [(0.015, 1.5), (0.03, 0.9)])
def test_a_gyro_bias_step_is_detected_soon(gyro_step, within_s):
    monitor = ConsistencyMonitor()
    assert keyframes(monitor, 30, seed=1) == []
    jumps = keyframes(monitor, 10, bias=[gyro_step, 0, 0], t0=9.0, seed=2)
    assert jumps and jumps[0] - 9.0 <= within_s
    assert monitor.adapting(jumps[0] + 0.1) and monitor.healthy


def test_a_persistent_disagreement_is_divergence():
    monitor = ConsistencyMonitor(ConsistencyParams(adapt=False))
    keyframes(monitor, 10, bias=[0.05, 0, 0], seed=3)
    assert not monitor.healthy and "disagree" in monitor.reason
    # and no consensus at all for `lost_keyframes` keyframes is divergence too
    monitor = ConsistencyMonitor()
    for i in range(4):
        monitor.keyframe(0.3 * (i + 1), None, 0.1)
    assert not monitor.healthy and "consensus" in monitor.reason


def flight_with_step(t_step, step=STEP, duration=12.0):
    flight = lawnmower_flight(duration, rest=1.0, seed=4, yaw=0.3)
    flight.imu[flight.t_imu >= t_step] += step
    return flight


def run(flight, consistency, duration=12.0):
    est = make_estimator(flight, params=VioParams(consistency=consistency))
    times, states, statuses = run_estimator(est, flight, duration)
    p, _, _ = truth_at(flight, times)
    return est, times, np.linalg.norm(states[:, 0:3] - p, axis=1), statuses


@pytest.mark.parametrize("t_step", [3.0, 6.5])
def test_a_bias_step_at_the_limits_is_absorbed(t_step):
    est, times, err, statuses = run(flight_with_step(t_step), ConsistencyParams())
    assert err.max() < 0.1, f"position error {err.max():.3f} m"
    assert statuses[-1].bias_jumps >= 1 and statuses[-1].healthy
    # re-converged: the gyro bias estimate holds the step within 3 mrad/s 2 s after it
    true_gyro_bias = flight_with_step(t_step).bias[-1, 3:6] + STEP[3:6]
    np.testing.assert_allclose(est.backend.bias.gyroscope(), true_gyro_bias, atol=3e-3)


def test_without_adaptation_the_step_diverges_and_is_flagged_before_0_3_m():
    t_step = 6.0
    est, times, err, statuses = run(flight_with_step(t_step), ConsistencyParams(adapt=False))
    assert err.max() > 1.0                      # the estimator alone does not take the step
    unhealthy = [t for t, s in zip(times, statuses) if t > t_step and not s.healthy]
    assert unhealthy, "divergence never flagged"
    t_flag = unhealthy[0]
    assert err[np.searchsorted(times, t_flag)] < 0.3
    assert "disagree" in statuses[np.searchsorted(times, t_flag)].health_reason
