"""The pure model (2.1) against physics and Drake's rotations (the LeafSystem over it:
tests/vehicle/test_quadrotor_rate_model.py)."""

import numpy as np

from vioquad_drake.core.rate_model import rate_model_dynamics, rate_model_jacobians
from vioquad_drake.core.rotations import quat_multiply


def random_quaternion(rng):
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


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
