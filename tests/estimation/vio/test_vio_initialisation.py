"""How the VIO initialises, against the truth of synthetic flights with exact geometry: at rest
on a vibrating platform with a large gyro bias, not at rest while the vehicle turns steadily
(which the IMU alone cannot tell from that bias), and in motion where the data never rests."""

import dataclasses

import numpy as np
import pytest

from vioquad_drake.core.port_types import GRAVITY
from vioquad_drake.core.rotations import quat_to_rotation, quat_to_yaw
from vioquad_drake.core.rotations import rot_exp
from vioquad_drake.estimation.vio.motion_init import (gravity_aligning_rotation, preintegrate,
                                                      so3_log)
from vioquad_drake.estimation.vio.vio_estimator import VioEstimator, VioParams

from tests.vio_synthetic import (Flight, ProjectingFrontEnd, lawnmower_flight, room_landmarks,
                                 rotor_vibration, scenario_stereo, truth_at)

RATE = 200.0
FPS = 20.0
DUMMY = np.zeros((2, 2), np.uint8)          # the projecting front ends ignore the pixels


def still_flight(duration, yaw_rate=0.0, gyro_bias=(0.0, 0.0, 0.0), vibrate=True, seed=0):
    """On the ground at z = 0.1 m, turning about the vertical at `yaw_rate`."""
    t = np.arange(0.0, duration, 1.0 / RATE)
    psi = 0.3 + yaw_rate * t
    q = np.column_stack([np.cos(psi / 2), np.zeros_like(t), np.zeros_like(t), np.sin(psi / 2)])
    truth = np.column_stack([np.zeros((len(t), 2)), np.full(len(t), 0.1), np.zeros((len(t), 3)),
                             q, np.zeros((len(t), 2)), np.full(len(t), yaw_rate)])
    rng = np.random.default_rng(seed)
    imu = np.column_stack([np.zeros((len(t), 2)), np.full(len(t), GRAVITY),
                           np.zeros((len(t), 2)), np.full(len(t), yaw_rate)])
    imu[:, 3:] += gyro_bias
    imu += rng.standard_normal(imu.shape) * np.repeat([2e-3, 1.7e-4], 3) * np.sqrt(RATE)
    if vibrate:
        a, g = rotor_vibration(t, seed)
        imu[:, :3] += a
        imu[:, 3:] += g
    bias = np.zeros((len(t), 6))
    bias[:, 3:] = gyro_bias
    return Flight(t_imu=t, imu=imu, truth_t=t, truth=truth, bias=bias)


def estimator_for(flight, t0=0.0):
    model, baseline, rig = scenario_stereo()
    est = VioEstimator(rig, VioParams(),
                       initial_pose_at=lambda t: (truth_at(flight, np.array([t]))[0][0],
                                                  quat_to_yaw(truth_at(flight,
                                                                       np.array([t]))[2][0, 6:10])))
    landmarks = room_landmarks()
    est.frontend = ProjectingFrontEnd(flight, model, baseline, landmarks, seed=1)
    est.init_frontend = ProjectingFrontEnd(flight, model, baseline, landmarks, seed=2)
    return est


def feed(est, flight, t0, t1):
    """IMU and frames (at FPS) from t0 to t1; returns (frame times, estimates)."""
    i = int(np.searchsorted(flight.t_imu, t0))
    times, states = [], []
    for t in np.arange(t0 + 1e-3, t1, 1.0 / FPS):
        while i < len(flight.t_imu) and flight.t_imu[i] <= t:
            est.add_imu(flight.t_imu[i], flight.imu[i, :3], flight.imu[i, 3:])
            i += 1
        est.add_stereo(t, DUMMY, DUMMY)
        if est.initialised:
            times.append(t)
            states.append(est.state_estimate())
    return np.array(times), np.array(states)


def test_vibration_model_has_the_real_spread():
    a, g = rotor_vibration(np.arange(0.0, 2.0, 1.0 / RATE))
    assert np.all((a.std(axis=0) > 0.2) & (a.std(axis=0) < 1.3))
    assert np.all((g.std(axis=0) > 0.01) & (g.std(axis=0) < 0.1))


@pytest.mark.parametrize("bias", [(0.1, -0.08, 0.15), (-0.15, 0.15, -0.05)])
def test_rest_on_a_vibrating_platform_with_a_large_gyro_bias(bias):
    """Rotors running (per-sample spread 10-50x the old thresholds), a gyro bias up to
    0.15 rad/s: initialises at rest as soon as the window is full, the mean rate taken as the
    bias (the camera saw nothing move), level from the mean specific force."""
    flight = still_flight(2.0, gyro_bias=bias)
    est = estimator_for(flight)
    times, states = feed(est, flight, 0.0, 2.0)
    assert est.init_method == "rest"
    assert est.t_init <= 0.6
    np.testing.assert_allclose(est.backend.bias.gyroscope(), bias, atol=0.004)
    R = quat_to_rotation(states[0, 6:10])
    assert np.degrees(np.arccos(np.clip(R[2, 2], -1, 1))) < 0.5
    assert np.max(np.linalg.norm(states[:, 0:3] - [0, 0, 0.1], axis=1)) < 0.02


def test_a_steady_turn_is_not_taken_for_a_gyro_bias():
    """Turning in place at 0.15 rad/s with no bias reads, to the IMU, exactly as the rest above
    with a 0.15 rad/s bias about z. The image shows the motion: it never initialises at rest;
    the in-motion alignment then finds the bias near zero, not 0.15."""
    flight = still_flight(3.0, yaw_rate=0.15)
    est = estimator_for(flight)
    feed(est, flight, 0.0, 3.0)
    assert est.init_method != "rest"
    if est.initialised:
        assert np.linalg.norm(est.backend.bias.gyroscope()) < 0.01


def test_in_motion_from_stereo_keyframes_and_preintegration():
    """Data that starts mid-flight (legs at ~1 m/s, turning): initialises in motion within
    about 1.5 s, with the true velocity, tilt and gyro bias, and tracks the truth after."""
    flight = lawnmower_flight(14.0, rest=1.0, seed=4, yaw=0.3)
    flight = dataclasses.replace(flight, imu=flight.imu + np.r_[0, 0, 0, 0.04, -0.03, 0.05])
    bias_g = flight.bias[:, 3:] + [0.04, -0.03, 0.05]
    est = estimator_for(flight)
    t0 = 4.0
    times, states = feed(est, flight, t0, 12.0)
    assert est.init_method == "motion"
    assert est.t_init - t0 < 1.8
    p, R, x = truth_at(flight, times)
    assert np.linalg.norm(x[0, 3:6]) > 0.3                      # it was moving
    assert np.linalg.norm(states[0, 3:6] - x[0, 3:6]) < 0.1
    R_est = quat_to_rotation(states[0, 6:10])
    assert np.degrees(np.linalg.norm(so3_log(R[0].T @ R_est))) < 1.5
    i = int(np.searchsorted(flight.t_imu, est.t_init))
    np.testing.assert_allclose(est.backend.bias.gyroscope(), bias_g[i], atol=0.01)
    assert np.max(np.linalg.norm(states[:, 0:3] - p, axis=1)) < 0.15


def test_preintegration_matches_a_known_motion():
    """Constant body rate and constant world acceleration (a body spinning at w while its
    specific force keeps it accelerating at a in W): Delta R, v, p against the closed form."""
    w = np.array([0.0, 0.0, 0.8])
    a_W, g = np.array([0.5, -0.2, 0.1]), np.array([0.0, 0.0, -GRAVITY])
    t = np.arange(0.0, 1.0 + 1e-9, 1.0 / RATE)
    R = np.array([rot_exp(w * ti) for ti in t])
    accel = np.einsum("nji,j->ni", R, a_W - g)                 # f_B = R^T (a - g)
    pre = preintegrate(t, accel, np.tile(w, (len(t), 1)), 0.1, 0.9, np.zeros(3))
    R0 = rot_exp(w * 0.1)
    np.testing.assert_allclose(pre.dR, rot_exp(w * 0.8), atol=1e-9)
    np.testing.assert_allclose(R0 @ pre.dv, (a_W - g) * 0.8, atol=2e-4)
    np.testing.assert_allclose(R0 @ pre.dp, 0.5 * (a_W - g) * 0.8 ** 2, atol=2e-4)


def test_gravity_alignment_takes_gravity_to_minus_z():
    g = np.array([1.0, -2.0, -9.5])
    R = gravity_aligning_rotation(g)
    np.testing.assert_allclose(R @ (g / np.linalg.norm(g)), [0, 0, -1], atol=1e-12)
