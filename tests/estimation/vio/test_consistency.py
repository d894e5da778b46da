"""GtsamVio's vision-IMU consistency test (estimation/vio/consistency.py): the innovation's
geometry, its false-alarm and detection behaviour on noise of the stated sigma, and the whole
estimator on exact synthetic geometry with an IMU bias step at the issue's limits (gyro 0.03
rad/s, accelerometer 0.15 m/s^2): absorbed with the adaptation, diverging and flagged before
0.3 m of error without it."""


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


SIGMA_R, SIGMA_P = 2e-3, 0.01        # the innovations' noise in these tests


def keyframes(monitor, n, bias=np.zeros(3), dt=0.3, t0=0.0, seed=0, stop_at_jump=False,
              strict=lambda i: True):
    """Feed n keyframes of innovations: noise of the covariance they come with plus a gyro
    bias error (which nothing absorbs here: that is the estimator's part); `strict(i)`:
    whether keyframe i had PnP's consensus at its own threshold."""
    rng = np.random.default_rng(seed)
    C = np.diag([SIGMA_R ** 2] * 3 + [SIGMA_P ** 2] * 3)
    jumps = []
    for i in range(n):
        t = t0 + (i + 1) * dt
        d = np.concatenate([rng.normal(0, SIGMA_R, 3) + np.asarray(bias) * dt,
                            rng.normal(0, SIGMA_P, 3)])
        if monitor.keyframe(t, d, C, strict=strict(i)):
            jumps.append(t)
            if stop_at_jump:
                break
    return jumps


def test_pnp_covariance_matches_the_scatter_of_pnp_on_noisy_pixels():
    """Monte Carlo: PnP on pixels with 0.5 px noise scatters as pnp_covariance says."""
    import cv2
    from vioquad_drake.estimation.vio.consistency import pnp_covariance
    rng = np.random.default_rng(5)
    K = np.array([[460.0, 0, 376], [0, 460.0, 240], [0, 0, 1]])
    points = np.column_stack([rng.uniform(-3, 3, 80), rng.uniform(-2, 2, 80),
                              rng.uniform(3, 10, 80)])
    rvec0, tvec0 = np.array([0.02, -0.01, 0.03]), np.array([0.1, 0.0, 0.05])
    exact, _ = cv2.projectPoints(points, rvec0, tvec0, K, None)
    poses, covs = [], []
    for _ in range(200):
        uv = exact.reshape(-1, 2) + rng.normal(0, 0.5, (80, 2))
        ok, rvec, tvec = cv2.solvePnP(points, uv, K, None, rvec0.copy(), tvec0.copy(),
                                      useExtrinsicGuess=True, flags=cv2.SOLVEPNP_ITERATIVE)
        poses.append(np.concatenate([rvec.ravel(), tvec.ravel()]))
        covs.append(pnp_covariance(points, uv, rvec, tvec, K))
    scatter = np.cov(np.array(poses).T)
    predicted = np.mean(covs, axis=0)
    np.testing.assert_allclose(np.sqrt(np.diag(scatter)), np.sqrt(np.diag(predicted)), rtol=0.25)


def test_noise_alone_rarely_looks_like_a_jump_and_never_like_divergence():
    monitor = ConsistencyMonitor()
    jumps = keyframes(monitor, 5000)
    # chi-square(6) at 0.999 per window, the largest of 5 windows: about 5-25 in 5000
    assert len(jumps) <= 30
    assert monitor.healthy


@pytest.mark.parametrize("gyro_step, within_s", [(0.015, 1.5), (0.03, 0.9)])
def test_a_gyro_bias_step_is_detected_soon(gyro_step, within_s):
    monitor = ConsistencyMonitor()
    assert keyframes(monitor, 30, seed=1) == []
    jumps = keyframes(monitor, 10, bias=[gyro_step, 0, 0], t0=9.0, seed=2, stop_at_jump=True)
    assert jumps and jumps[0] - 9.0 <= within_s
    assert monitor.adapting(jumps[0] + 0.1) and monitor.healthy
    # a gross disagreement the loosened bias does not absorb is divergence once it has held
    # for a second; a mild one (half the step, chi2 under twice the threshold) is not
    keyframes(monitor, 10, bias=[gyro_step, 0, 0], t0=jumps[0], seed=3)
    assert monitor.healthy == (gyro_step < 0.02)
    if not monitor.healthy:
        assert "disagree" in monitor.reason


def test_a_persistent_disagreement_is_divergence_and_missing_vision_is_not():
    monitor = ConsistencyMonitor(ConsistencyParams(adapt=False))
    keyframes(monitor, 10, bias=[0.05, 0, 0], seed=3)
    assert not monitor.healthy and "disagree" in monitor.reason
    monitor = ConsistencyMonitor()
    for i in range(20):                     # PnP without consensus: no evidence either way
        monitor.keyframe(0.3 * (i + 1), None, None)
    assert monitor.healthy


def test_keyframes_found_only_at_the_retry_threshold_set_off_jumps_not_divergence():
    """The same persistent disagreement: on keyframes whose PnP consensus came only from the
    wider retry threshold it is a jump (the cheap response) but never divergence; with one
    keyframe in three strict it is divergence, but no earlier than with all strict."""
    def first_alarm(strict, n=20):
        """The number of keyframes after which the monitor is first unhealthy (None: never),
        and the jumps it reported over n."""
        for k in range(1, n + 1):
            monitor = ConsistencyMonitor(ConsistencyParams(adapt=False))
            jumps = keyframes(monitor, k, bias=[0.05, 0, 0], seed=3, strict=strict)
            if not monitor.healthy:
                return k, jumps
        return None, jumps

    loose, jumps = first_alarm(lambda i: False)
    assert loose is None and jumps
    all_strict, _ = first_alarm(lambda i: True)
    mixed, _ = first_alarm(lambda i: i % 3 == 2)
    assert all_strict is not None and mixed is not None and mixed >= all_strict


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
