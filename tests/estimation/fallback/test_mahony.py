"""Mahony's complementary filter against an exact attitude trajectory: R(t) from Z-Y-X Euler
angles in closed form, omega_B(t) from their rates, gyro = omega + bias + noise, accel the
specific force of a steady hover with drag (f_B = R^T [0, 0, g]) + noise (the IMU's noise
densities at 200 Hz)."""

import math

import numpy as np
import pytest

from vioquad_drake.core.port_types import GRAVITY
from vioquad_drake.core.rotations import quat_multiply, quat_to_rotation, quat_to_yaw, rotation_to_quat
from vioquad_drake.estimation.fallback.mahony import (MahonyGains, integrate_gyro, level_rotation,
                                                      mahony_initial, mahony_step)

DT = 0.005
GYRO_STD = 1.7e-4 * math.sqrt(200.0)      # rad/s per sample
ACCEL_STD = 2.0e-3 * math.sqrt(200.0)     # m/s^2 per sample


def euler(phi, theta, psi):
    cr, sr, cp, sp, cy, sy = (math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta),
                              math.cos(psi), math.sin(psi))
    return (np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
            @ np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
            @ np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]]))


def trajectory(t):
    """(R_WB, omega_B): rolling +-0.15 rad, pitching +-0.1 rad, yawing at 0.2 rad/s."""
    phi, dphi = 0.15 * math.sin(0.5 * t), 0.075 * math.cos(0.5 * t)
    theta, dtheta = 0.1 * math.sin(0.8 * t + 1.0), 0.08 * math.cos(0.8 * t + 1.0)
    psi, dpsi = 0.2 * t, 0.2
    omega = np.array([dphi - dpsi * math.sin(theta),
                      dtheta * math.cos(phi) + dpsi * math.cos(theta) * math.sin(phi),
                      -dtheta * math.sin(phi) + dpsi * math.cos(theta) * math.cos(phi)])
    return euler(phi, theta, psi), omega


def up_error_deg(q, R_true) -> float:
    """Roll/pitch error: angle between W's up seen in the body by the estimate and by truth
    (yaw-free: nothing measures yaw)."""
    c = float(np.clip(quat_to_rotation(q)[2, :] @ R_true[2, :], -1.0, 1.0))
    return math.degrees(math.acos(c))


def run(q, b, bias_of_t, t_end, seed=0):
    rng = np.random.default_rng(seed)
    log = []
    for k in range(int(round(t_end / DT))):
        t = k * DT
        R, omega = trajectory(t)
        bias = bias_of_t(t)
        gyro = omega + bias + GYRO_STD * rng.standard_normal(3)
        accel = R.T @ np.array([0.0, 0.0, GRAVITY]) + ACCEL_STD * rng.standard_normal(3)
        q, b = mahony_step(q, b, gyro, accel, DT)
        log.append((t + DT, up_error_deg(q, trajectory(t + DT)[0]), *(b - bias)))
    return q, b, np.array(log)


def test_the_euler_rates_are_the_body_rates():
    # The test's own truth: integrating its omega reproduces its R (to the step's order).
    q = rotation_to_quat(trajectory(0.0)[0])[0]
    for k in range(2000):
        q = integrate_gyro(q, trajectory((k + 0.5) * 0.001)[1], 0.001)
    np.testing.assert_allclose(quat_to_rotation(q), trajectory(2.0)[0], atol=1e-6)


def test_converges_to_roll_pitch_and_gyro_bias_from_a_wrong_start():
    bias = np.array([0.01, -0.02, 0.005])
    q0 = rotation_to_quat(euler(0.17, 0.0, 0.0) @ trajectory(0.0)[0])[0]   # 10 deg off in roll
    _, b, log = run(q0, np.zeros(3), lambda t: bias, 40.0)
    t, tilt = log[:, 0], log[:, 1]
    assert tilt[0] > 9.0
    # Tilt time constant ~1/k_P = 1 s: under 1 deg within 5 s, under 0.25 deg after 20 s.
    assert np.max(tilt[t > 5.0]) < 1.0
    assert np.max(tilt[t > 20.0]) < 0.25
    # x, y bias (observable through gravity) within 2 mrad/s after 30 s (bias time ~9 s).
    assert np.max(np.abs(log[t > 30.0, 2:4])) < 0.002
    assert np.all(np.abs(b) <= MahonyGains.bias_max)


def test_a_gyro_bias_step_is_relearnt_with_the_tilt_kept_small():
    """A gyro bias step as large as the VIO must absorb: 0.03 rad/s in x at t = 20 s."""
    bias = np.array([0.01, -0.02, 0.005])
    step = np.array([0.03, 0.0, 0.0])
    q0 = rotation_to_quat(trajectory(0.0)[0])[0]
    _, _, log = run(q0, bias.copy(), lambda t: bias + (step if t >= 20.0 else 0.0), 70.0)
    t, tilt, bx = log[:, 0], log[:, 1], log[:, 2]
    after = t >= 20.0
    # Linear theory (poles 0.11, 0.89 1/s): peak 1.4 deg about 2.7 s after the step.
    assert np.max(tilt[after]) < 2.0
    assert np.max(tilt[after]) > 0.8          # the step did disturb it (the test sees it)
    # Bias error below 5 mrad/s within 20 s of the step, below 2 mrad/s by the end.
    relearnt = t[after][np.argmax(np.abs(bx[after]) < 0.005)] - 20.0
    assert relearnt < 20.0
    assert np.all(np.abs(bx[t > 40.0]) < 0.005) and abs(bx[-1]) < 0.002
    assert np.max(tilt[t > 50.0]) < 0.3


def test_without_correction_far_from_g_the_gyro_carries_the_attitude():
    # 1.3 g (a climb) outside the 1.5 m/s^2 band: no accelerometer correction, no bias change.
    q0 = rotation_to_quat(euler(0.1, 0.0, 0.0))[0]
    q, b = mahony_step(q0, np.zeros(3), np.zeros(3), [0.0, 0.0, 1.3 * GRAVITY], DT)
    np.testing.assert_allclose(q, q0, atol=1e-12)
    np.testing.assert_array_equal(b, 0.0)
    # At g the same error is corrected toward level.
    q, _ = mahony_step(q0, np.zeros(3), np.zeros(3), [0.0, 0.0, GRAVITY], DT)
    assert up_error_deg(q, np.eye(3)) < up_error_deg(q0, np.eye(3))


def test_bias_is_clamped_and_nan_is_held():
    q0 = rotation_to_quat(euler(0.5, 0.0, 0.0))[0]
    q, b = q0, np.full(3, 0.099)
    for _ in range(100):
        q, b = mahony_step(q, b, np.zeros(3), [0.0, 0.0, GRAVITY], DT, ki=50.0)
    assert np.all(np.abs(b) <= MahonyGains.bias_max + 1e-12)
    q2, b2 = mahony_step(q, b, [np.nan, 0, 0], [0.0, 0.0, GRAVITY], DT)
    np.testing.assert_array_equal(q2, q)
    np.testing.assert_array_equal(b2, b)


def test_initialisation_at_rest_on_a_slope():
    rng = np.random.default_rng(3)
    R = euler(0.05, -0.08, 0.0)
    yaw = 1.1
    f = R.T @ [0, 0, GRAVITY] + ACCEL_STD * rng.standard_normal((100, 3))
    bias = np.array([0.004, -0.003, 0.002])
    w = bias + GYRO_STD * rng.standard_normal((100, 3))
    q, b = mahony_initial(f.mean(axis=0), w.mean(axis=0), yaw)
    assert up_error_deg(q, R) < 0.05
    assert quat_to_yaw(q) == pytest.approx(yaw, abs=1e-9)     # the given yaw, whatever the slope
    np.testing.assert_allclose(b, bias, atol=1e-3)
    np.testing.assert_allclose(level_rotation([0, 0, 1], yaw), euler(0, 0, yaw), atol=1e-12)


def test_float_quaternion_step_agrees_with_core_rotations():
    # The hot path's inline algebra against core.rotations: zero correction, exact rate.
    q0 = rotation_to_quat(euler(0.2, -0.1, 0.4))[0]
    omega = np.array([0.3, -0.2, 0.5])
    q, _ = mahony_step(q0, np.zeros(3), omega, [0.0, 0.0, 0.0], DT)    # |f| = 0: no correction
    angle = np.linalg.norm(omega) * DT
    dq = np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * omega / np.linalg.norm(omega)])
    np.testing.assert_allclose(q, quat_multiply(q0, dq), atol=1e-12)
