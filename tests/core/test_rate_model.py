"""QuadrotorRateModel and the pure model (2.1) against physics and Drake's rotations."""

import numpy as np
import pytest
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RollPitchYaw, RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from vioquad_drake.core.port_types import GRAVITY
from vioquad_drake.core.rate_model import rate_model_dynamics, rate_model_jacobians, rk4_step
from vioquad_drake.core.rotations import quat_multiply
from vioquad_drake.vehicle.quadrotor_rate_model import QuadrotorRateModel


def random_quaternion(rng):
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


def simulate_model(x0, u, t_end, accuracy=1e-10):
    builder = DiagramBuilder()
    model = builder.AddSystem(QuadrotorRateModel(initial_state=x0))
    source = builder.AddSystem(ConstantVectorSource(u))
    builder.Connect(source.get_output_port(), model.get_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.get_mutable_integrator().set_target_accuracy(accuracy)
    simulator.AdvanceTo(t_end)
    return model.get_output_port().Eval(model.GetMyContextFromRoot(simulator.get_context()))


def test_hover_is_an_equilibrium():
    rng = np.random.default_rng(1)
    x = np.zeros(10)
    x[0:3] = rng.normal(size=3)
    yaw = 0.7
    x[6:10] = [np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]   # any yaw, level
    xdot = rate_model_dynamics(x, [GRAVITY, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(xdot, np.zeros(10), atol=1e-12)
    x_end = simulate_model(x, [GRAVITY, 0, 0, 0], 3.0)
    np.testing.assert_allclose(x_end, x, atol=1e-9)


def test_zero_thrust_is_free_fall():
    x0 = np.zeros(10)
    x0[2] = 10.0
    x0[3:6] = [1.0, -0.5, 2.0]
    x0[6:10] = RotationMatrix(RollPitchYaw(0.3, -0.2, 1.0)).ToQuaternion().wxyz()
    t = 1.3
    x = simulate_model(x0, [0.0, 0.0, 0.0, 0.0], t)
    expected_p = x0[0:3] + x0[3:6] * t + 0.5 * np.array([0, 0, -GRAVITY]) * t ** 2
    np.testing.assert_allclose(x[0:3], expected_p, atol=1e-7)
    np.testing.assert_allclose(x[3:6], x0[3:6] + np.array([0, 0, -GRAVITY]) * t, atol=1e-7)
    np.testing.assert_allclose(x[6:10], x0[6:10], atol=1e-9)   # no rate: attitude fixed


@pytest.mark.parametrize("omega", [[1.0, 0.0, 0.0], [0.0, -0.7, 0.0], [0.3, 0.4, -0.5]])
def test_constant_body_rate_rotates_as_drake_says(omega):
    omega = np.array(omega)
    R0 = RotationMatrix(RollPitchYaw(0.1, 0.2, -0.4))
    x0 = np.zeros(10)
    x0[6:10] = R0.ToQuaternion().wxyz()
    t = 1.7
    x = simulate_model(x0, np.concatenate([[GRAVITY], omega]), t)
    angle = np.linalg.norm(omega) * t
    from pydrake.common.eigen_geometry import AngleAxis

    # Body-fixed rates: R(t) = R0 * exp(t [omega]x).
    R_expected = R0 @ RotationMatrix(AngleAxis(angle, omega / np.linalg.norm(omega)))
    R_model = RotationMatrix(Quaternion(x[6:10] / np.linalg.norm(x[6:10])))
    np.testing.assert_allclose(R_model.matrix(), R_expected.matrix(), atol=1e-7)


def test_quaternion_norm_is_kept():
    x0 = np.zeros(10)
    x0[6:10] = [1.0, 0.0, 0.0, 0.0]
    x = simulate_model(x0, [GRAVITY, 2.0, -1.5, 0.8], 10.0)
    assert abs(np.linalg.norm(x[6:10]) - 1.0) < 1e-7
    # RK4 steps keep it too (to the method's order).
    x = x0.copy()
    for _ in range(1000):
        x = rk4_step(x, np.array([GRAVITY, 2.0, -1.5, 0.8]), 0.01)
    assert abs(np.linalg.norm(x[6:10]) - 1.0) < 1e-8


def test_lambda_matches_hamilton_product():
    rng = np.random.default_rng(2)
    q, w = random_quaternion(rng), rng.normal(size=3)
    x = np.concatenate([np.zeros(6), q])
    qdot = rate_model_dynamics(x, np.concatenate([[5.0], w]))[6:10]
    np.testing.assert_allclose(qdot, 0.5 * quat_multiply(q, np.concatenate([[0.0], w])))


def test_jacobians_match_finite_differences():
    rng = np.random.default_rng(3)
    for _ in range(5):
        x = np.concatenate([rng.normal(size=6), random_quaternion(rng)])
        u = np.concatenate([[rng.uniform(2, 15)], rng.normal(size=3)])
        A, B = rate_model_jacobians(x, u)
        eps = 1e-6
        A_fd = np.column_stack([(rate_model_dynamics(x + eps * e, u)
                                 - rate_model_dynamics(x - eps * e, u)) / (2 * eps)
                                for e in np.eye(10)])
        B_fd = np.column_stack([(rate_model_dynamics(x, u + eps * e)
                                 - rate_model_dynamics(x, u - eps * e)) / (2 * eps)
                                for e in np.eye(4)])
        np.testing.assert_allclose(A, A_fd, atol=1e-7)
        np.testing.assert_allclose(B, B_fd, atol=1e-7)


def test_vectorised_over_horizon():
    rng = np.random.default_rng(4)
    X = np.concatenate([rng.normal(size=(7, 6)),
                        np.array([random_quaternion(rng) for _ in range(7)])], axis=1)
    U = np.concatenate([rng.uniform(2, 15, size=(7, 1)), rng.normal(size=(7, 3))], axis=1)
    A, B = rate_model_jacobians(X, U)
    F = rate_model_dynamics(X, U)
    for i in range(7):
        Ai, Bi = rate_model_jacobians(X[i], U[i])
        np.testing.assert_allclose(A[i], Ai)
        np.testing.assert_allclose(B[i], Bi)
        np.testing.assert_allclose(F[i], rate_model_dynamics(X[i], U[i]))
