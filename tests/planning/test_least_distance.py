"""The exact least-distance solver against closed forms and an independent solver: the
projection of the origin onto one half-space and onto a box, a problem with a known active
set, Farkas's certificate of an infeasible pair, and random problems against Clarabel
(Drake's interior-point solver)."""

import numpy as np
import pytest

from vioquad_drake.planning.least_distance import (INFEASIBLE, SOLVED, least_distance)


def test_one_half_space_is_the_closed_form_projection():
    """min |z|^2 s.t. g.z <= h with h < 0: z* = h g / |g|^2, and z* = -G' lambda (the
    multipliers of min |z|^2 / 2)."""
    g, h = np.array([3.0, -4.0, 12.0]), -26.0
    res = least_distance(g[None], np.array([h]))
    assert res.status == SOLVED
    np.testing.assert_allclose(res.z, h * g / (g @ g), atol=1e-12)
    np.testing.assert_allclose(-g * res.multipliers[0], res.z, atol=1e-12)


def test_an_inactive_row_leaves_the_origin():
    res = least_distance(np.array([[1.0, 2.0]]), np.array([5.0]))
    assert res.status == SOLVED
    np.testing.assert_allclose(res.z, 0.0, atol=1e-15)
    assert res.multipliers[0] == 0.0


def test_a_box_away_from_the_origin_gives_its_nearest_corner():
    """z >= lo componentwise (lo > 0 in some axes): z* = max(lo, 0)."""
    lo = np.array([0.5, -1.0, 2.0, 0.0])
    res = least_distance(-np.eye(4), -lo)
    assert res.status == SOLVED
    np.testing.assert_allclose(res.z, np.maximum(lo, 0.0), atol=1e-12)


def test_an_infeasible_pair_returns_farkas_certificate():
    """z1 >= 1 and z1 <= -1: no z; u >= 0 with G' u = 0 and h' u < 0 names exactly the two."""
    G = np.array([[-1.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    h = np.array([-1.0, -1.0, 10.0])
    res = least_distance(G, h)
    assert res.status == INFEASIBLE and res.z is None
    u = res.multipliers
    assert np.all(u >= 0) and u[2] == 0.0 and u[0] > 0 and u[1] > 0
    np.testing.assert_allclose(G.T @ u, 0.0, atol=1e-12)
    assert h @ u < 0


@pytest.mark.parametrize("seed", range(6))
def test_random_problems_match_clarabel(seed):
    from pydrake.solvers import ClarabelSolver, MathematicalProgram
    rng = np.random.default_rng(seed)
    n, m = 30, 200
    G = rng.normal(size=(m, n))
    G /= np.linalg.norm(G, axis=1, keepdims=True)
    z_in = rng.normal(size=n) * 3.0            # a feasible point well away from the origin
    h = G @ z_in + rng.uniform(0.0, 2.0, m)
    res = least_distance(G, h)
    prog = MathematicalProgram()
    z = prog.NewContinuousVariables(n)
    prog.AddQuadraticCost(2.0 * np.eye(n), np.zeros(n), z, is_convex=True)
    prog.AddLinearConstraint(G, np.full(m, -np.inf), h, z)
    ref = ClarabelSolver().Solve(prog)
    assert ref.is_success() and res.status == SOLVED
    z_ref = ref.GetSolution(z)
    assert np.max(G @ res.z - h) <= 1e-9
    assert res.z @ res.z <= z_ref @ z_ref * (1 + 1e-7) + 1e-9     # no worse than Clarabel
    np.testing.assert_allclose(res.z, z_ref, atol=1e-5 * max(1.0, np.linalg.norm(z_ref)))
    # KKT: z = -G' lambda, lambda >= 0, complementary slackness.
    lam = res.multipliers
    assert np.all(lam >= 0)
    np.testing.assert_allclose(-G.T @ lam, res.z, atol=1e-8)
    assert np.max(lam * np.abs(G @ res.z - h)) <= 1e-8
