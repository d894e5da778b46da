"""The mixer and its PX4-style desaturation (pure), against the allocation matrix."""

import numpy as np

from vioquad_drake.vehicle.body_rate_controller import (RateLoop, allocation_matrix, mix,
                                                        rate_loop_step)

XY = np.array([[1, -1], [-1, 1], [1, 1], [-1, -1]]) * 0.25 / np.sqrt(2)
A = allocation_matrix(XY, 0.016, [-1, -1, 1, 1])
A_INV = np.linalg.inv(A)


def test_unsaturated_wrench_is_reproduced_exactly():
    wrench = np.array([14.7, 0.3, -0.2, 0.02])
    f = mix(wrench[0], wrench[1:], A_INV, 7.0)
    np.testing.assert_allclose(A @ f, wrench, atol=1e-12)


def test_geometry_of_the_allocation():
    # Front rotors (x > 0) pushing harder pitch the nose up: negative pitch torque about y.
    f = np.array([2.0, 1.0, 2.0, 1.0])   # FR, RL, FL, RR
    assert (A @ f)[2] < 0
    # Left rotors (y > 0) pushing harder roll right: positive torque about x.
    f = np.array([1.0, 2.0, 2.0, 1.0])
    assert (A @ f)[1] > 0


def test_saturation_keeps_roll_pitch_and_limits():
    # Ask for far more roll than the rotors can give at high collective.
    f = mix(27.0, np.array([3.0, 0.0, 0.1]), A_INV, 7.0)
    assert np.all(f >= 0) and np.all(f <= 7.0)
    achieved = A @ f
    assert achieved[1] > 0.9 * (7.0 * 2 * XY[:, 1].max())   # roll authority used fully
    assert abs(achieved[2]) < 1e-9                            # no pitch introduced


def test_yaw_gives_way_first():
    f = mix(27.5, np.array([0.0, 0.0, 0.5]), A_INV, 7.0)
    achieved = A @ f
    assert np.all(f <= 7.0 + 1e-12)
    assert achieved[0] > 27.0 - 1e-9          # thrust kept
    assert 0 <= achieved[3] < 0.5             # yaw reduced


def test_zero_thrust_gives_zero_rotors():
    np.testing.assert_allclose(mix(0.0, np.zeros(3), A_INV, 7.0), 0.0)


def test_rate_loop_step_is_the_pid_law_and_the_mixer():
    """rate_loop_step against the law written with numpy: omega_B = R^T omega_W, integral
    clamped, derivative on the measurement low-passed, torque = J alpha + omega x J omega,
    then `mix`; random states, memories and commands."""
    from vioquad_drake.core.rotations import quat_to_rotation
    rng = np.random.default_rng(4)
    J = np.diag([0.011, 0.012, 0.021]) + 0.001
    kp, ki, kd = np.array([0.15, 0.15, 0.2]), np.array([0.2, 0.2, 0.1]), np.array([3e-3] * 3)
    loop = RateLoop(J=J.tolist(), kp=tuple(kp), ki=tuple(ki), kd=tuple(kd),
                    integrator_limit=0.3, dt=0.002, d_alpha=0.4, mass=1.5,
                    allocation_inverse=A_INV.tolist(), max_thrust=7.0)
    for _ in range(200):
        q = rng.normal(size=4)
        x = np.concatenate([q, rng.normal(size=3), rng.normal(size=3) * 2, rng.normal(size=3)])
        u = np.concatenate([[rng.uniform(-2.0, 25.0)], rng.normal(size=3) * 2])
        memory = rng.normal(size=13) * 0.3
        omega = quat_to_rotation(q / np.linalg.norm(q)).T @ x[7:10]
        error = u[1:] - omega
        integral = np.clip(memory[0:3] + error * 0.002, -0.3, 0.3)
        d_filt = memory[3:6] + 0.4 * (-(omega - memory[6:9]) / 0.002 - memory[3:6])
        torque = J @ (kp * error + ki * integral + kd * d_filt) + np.cross(omega, J @ omega)
        thrusts = mix(1.5 * max(u[0], 0.0), torque, A_INV, 7.0)
        np.testing.assert_allclose(
            rate_loop_step(u.tolist(), x.tolist(), memory.tolist(), loop),
            np.concatenate([integral, d_filt, omega, thrusts]), rtol=1e-12, atol=1e-12)
