"""The min-snap QP (2.4)-(2.12) against closed forms and numerical integration, its boundary
conditions and continuity, the time allocation, and the search lawnmower."""

import dataclasses
from math import factorial

import numpy as np
import pytest

from vioquad_drake.planning.landing_planner import plan_landing
from vioquad_drake.planning.min_snap import PiecewiseLayout, unit_gram
from vioquad_drake.planning.search_trajectory import lawnmower_waypoints, plan_search
from vioquad_drake.planning.time_allocation import landing_duration, thesis_duration

G = 9.81
REST_HEIGHT = 0.1
PAD = np.array([4.0, 4.0, 0.0])
START = dict(r0=np.array([3.6, 4.3, 1.5]), v0=np.array([-0.8, 0.5, 0.2]),
             a0=np.array([0.4, -0.3, 0.5]), yaw0=0.4)


def plan(scenario, camera, fov=False, segments=8, pad_velocity=(0.0, 0.0, 0.0), **start):
    s = {**START, **start}
    config = dataclasses.replace(scenario.planner, fov=fov, segments=segments)
    return plan_landing(2.0, s["r0"], s["v0"], s["a0"], s["yaw0"], PAD, 1.2, pad_velocity,
                        config, camera, REST_HEIGHT)


def septic_closed_form(T, r0, v0, a0, r1, v1):
    """argmin int ||r''''||^2 on [0, T] with r, r', r'' fixed at 0, r, r', r'' = 0, r''' = 0 at
    T and r''' free at 0: Euler-Lagrange gives r^(8) = 0 (one septic) and the free jerk its
    natural condition r''''(0) = 0. Coefficients (8, 3), ascending powers of t."""
    M = np.zeros((8, 8))
    rhs = np.zeros((8, 3))
    for row, p in enumerate((0, 1, 2, 4)):
        M[row, p] = factorial(p)
    for p in range(4):
        for i in range(p, 8):
            M[4 + p, i] = factorial(i) / factorial(i - p) * T ** (i - p)
    rhs[0], rhs[1], rhs[2], rhs[4], rhs[5] = r0, v0, a0, r1, v1
    return np.linalg.solve(M, rhs)


def poly_derivative(coeffs, t, p):
    return sum(coeffs[i] * factorial(i) / factorial(i - p) * t ** (i - p)
               for i in range(p, len(coeffs)))


@pytest.mark.parametrize("segments", [1, 4, 8, 10])
def test_unconstrained_plan_is_the_closed_form_septic(scenario, camera, segments):
    p = plan(scenario, camera, segments=segments)
    assert p.success and p.method == "none"
    T = p.duration
    end = PAD + [0.0, 0.0, REST_HEIGHT + scenario.planner.end_height_margin]
    coeffs = septic_closed_form(T, START["r0"], START["v0"], START["a0"], end,
                                [0.0, 0.0, -scenario.planner.v_land])
    t_local = np.linspace(0.0, T, 257)
    for p_order in range(5):
        got = p.reference.position.derivative(p_order).vector_values(p.reference.t0 + t_local).T
        want = np.array([poly_derivative(coeffs, t, p_order) for t in t_local])
        assert np.max(np.abs(got - want)) <= 1e-6 * np.max(np.abs(want)), p_order


def test_m_segments_equal_one_segment(scenario, camera):
    one, eight = plan(scenario, camera, segments=1), plan(scenario, camera, segments=8)
    t = one.reference.t0 + np.linspace(0.0, one.duration, 301)
    for k in range(5):
        a = one.reference.position.derivative(k).vector_values(t)
        b = eight.reference.position.derivative(k).vector_values(t)
        assert np.max(np.abs(a - b)) <= 1e-6 * np.max(np.abs(a))


def knot_jumps(pp, max_order):
    """Largest |left - right| of derivatives 0..max_order at each interior break, relative to
    the derivative's size, from the segments' own polynomials."""
    worst = np.zeros(max_order + 1)
    breaks = pp.get_segment_times()
    for j in range(pp.get_number_of_segments() - 1):
        T = breaks[j + 1] - breaks[j]
        for row in range(pp.rows()):
            left, right = pp.getPolynomial(j, row, 0), pp.getPolynomial(j + 1, row, 0)
            for p in range(max_order + 1):
                a = left.EvaluateUnivariate(T, p)
                b = right.EvaluateUnivariate(0.0, p)
                worst[p] = max(worst[p], abs(a - b) / max(1.0, abs(a)))
    return worst


@pytest.fixture(scope="module")
def constrained(scenario, camera):
    """A guaranteed plan whose FOV rows bind (moving away from the pad at 1 m/s)."""
    config = dataclasses.replace(scenario.planner, fov=True, fov_method="sampled")
    p = plan_landing(0.0, PAD + [-0.3, -0.3, 1.5], [-1.0, 0.0, 0.0], np.zeros(3), 0.0, PAD, 1.2,
                     np.zeros(3), config, camera, REST_HEIGHT)
    assert p.success and p.solves >= 1, p.message
    return p


def test_continuity_to_snap_at_every_knot(scenario, camera, constrained):
    for p in (plan(scenario, camera), constrained):
        assert np.all(knot_jumps(p.reference.position, 4) < 1e-9)
        assert np.all(knot_jumps(p.reference.yaw, 2) < 1e-9)
    search = plan_search(0.0, [0.0, 0.0, 1.5], scenario.search, scenario.planner)
    assert np.all(knot_jumps(search.reference.position, 4) < 1e-9)


def test_boundary_conditions_exact(scenario, camera, constrained):
    cfg = scenario.planner
    unconstrained = plan(scenario, camera)
    cases = [(unconstrained, START["r0"], START["v0"], START["a0"], START["yaw0"]),
             (constrained, PAD + [-0.3, -0.3, 1.5], [-1.0, 0.0, 0.0], np.zeros(3), 0.0)]
    for p, r0, v0, a0, yaw0 in cases:
        ref = p.reference
        pos, vel, acc, jerk, yaw, yaw_rate = ref.flat_outputs(np.array([ref.t0, ref.t_end]))
        np.testing.assert_allclose(pos[0], r0, atol=1e-9)
        np.testing.assert_allclose(vel[0], v0, atol=1e-9)
        np.testing.assert_allclose(acc[0], a0, atol=1e-8)
        assert yaw[0] == pytest.approx(yaw0, abs=1e-9)
        assert yaw_rate[0] == pytest.approx(0.0, abs=1e-9)
        np.testing.assert_allclose(pos[1], PAD + [0, 0, REST_HEIGHT + cfg.end_height_margin],
                                   atol=1e-9)
        np.testing.assert_allclose(vel[1], [0.0, 0.0, -cfg.v_land], atol=1e-9)
        np.testing.assert_allclose(acc[1], 0.0, atol=1e-8)
        np.testing.assert_allclose(jerk[1], 0.0, atol=1e-7)
        assert yaw[1] == pytest.approx(1.2, abs=1e-9)
        assert yaw_rate[1] == pytest.approx(0.0, abs=1e-9)


def test_moving_pad_end_and_past_the_end(scenario, camera):
    v_pad = np.array([0.3, -0.2, 0.0])
    p = plan(scenario, camera, pad_velocity=v_pad)
    ref, cfg = p.reference, scenario.planner
    end = PAD + v_pad * p.duration + [0.0, 0.0, REST_HEIGHT + cfg.end_height_margin]
    np.testing.assert_allclose(ref.position_many([ref.t_end])[0], end, atol=1e-9)
    # Past the end: descend at v_land plus the pad's velocity (docs/DESIGN.md, "Abstract values").
    pos, vel, acc, *_ = ref.flat_outputs_extended(np.array([ref.t_end + 0.5]))
    np.testing.assert_allclose(vel[0], v_pad + [0, 0, -cfg.v_land], atol=1e-12)
    np.testing.assert_allclose(pos[0], end + 0.5 * (v_pad + [0, 0, -cfg.v_land]), atol=1e-9)
    assert ref.kind == "landing"


@pytest.mark.parametrize("k", [2, 4])
def test_gram_matrix_against_numerical_integration(k):
    rng = np.random.default_rng(3)
    breaks = np.concatenate([[1.0], 1.0 + np.cumsum(rng.uniform(0.2, 1.5, 5))])
    layout = PiecewiseLayout(breaks, order=7)
    c = rng.normal(size=layout.axis_size)
    exact = c @ layout.cost_matrix(k) @ c
    # Gauss-Legendre on each segment of the k-th derivative in local (unscaled) time.
    x, w = np.polynomial.legendre.leggauss(12)
    numeric = 0.0
    for j, T in enumerate(layout.durations):
        coeffs = c[j * 8:(j + 1) * 8] * T ** -np.arange(8.0)   # normalised -> local time
        dk = np.polynomial.polynomial.polyder(coeffs, k)
        t = 0.5 * T * (x + 1.0)
        numeric += 0.5 * T * np.sum(w * np.polynomial.polynomial.polyval(t, dk) ** 2)
    assert exact == pytest.approx(numeric, rel=1e-10)
    # The exact formula has no off-diagonal half-weighting (the thesis code's 0.5).
    G = unit_gram(7, 4)
    assert G[4, 5] == pytest.approx(24 * 120 / 2)


def test_time_allocation(scenario):
    cfg = scenario.planner
    # The thesis's t_dur = h / |s_base exp(-mu clamp(v_z, -1, 1))|.
    assert thesis_duration(1.2, 0.0, 0.43, 0.45) == pytest.approx(1.2 / 0.43)
    assert thesis_duration(1.2, -3.0, 0.43, 0.45) == pytest.approx(1.2 / (0.43 * np.exp(0.45)))
    assert thesis_duration(-0.1, 0.0, 0.43, 0.45) == 0.0
    a = landing_duration(1.45, 0.3, [0.0, 0.0, 0.0], cfg)
    assert (a.duration, a.binding) == (pytest.approx(1.45 / 0.43), "t_dur")
    a = landing_duration(0.05, 0.1, [0.0, 0.0, 0.0], cfg)
    assert (a.duration, a.binding, a.t_dur) == (cfg.t_min, "t_min", pytest.approx(0.05 / 0.43))
    a = landing_duration(0.5, 4.0, [0.0, 0.0, 0.0], cfg)
    assert (a.duration, a.binding) == (pytest.approx(4.0 / cfg.v_max), "lateral")
    a = landing_duration(0.2, 0.1, [3.0, 4.0, 0.0], cfg)
    assert (a.duration, a.binding) == (pytest.approx(5.0 / cfg.a_max), "stop")


def test_search_lawnmower(scenario):
    search = scenario.search
    p = plan_search(1.0, [0.0, 0.0, search.altitude], search, scenario.planner, yaw=0.3)
    assert p.success and p.reference.kind == "search"
    corners = lawnmower_waypoints(search)
    assert len(corners) == 2 * len(search.y_lines)
    ref = p.reference
    # Through every corner (2.7) and at rest there, at the search altitude, yaw held.
    knots = np.array(ref.position.get_segment_times())
    at_knots, v_knots = ref.flat_outputs(knots)[0:2]
    for corner in corners:
        k = np.argmin(np.linalg.norm(at_knots - corner, axis=1))
        np.testing.assert_allclose(at_knots[k], corner, atol=1e-9)
        np.testing.assert_allclose(v_knots[k], 0.0, atol=1e-9)
    pos, vel, acc, _, yaw, _ = ref.flat_outputs(np.linspace(ref.t0, ref.t_end, 3000))
    # Straight lines inside the area: no overshoot past the search rectangle.
    x0, x1 = search.x_range
    assert pos[:, 0].min() > x0 - 1e-6 and pos[:, 0].max() < x1 + 1e-6
    assert pos[:, 1].min() > min(search.y_lines) - 1e-6
    assert pos[:, 1].max() < max(search.y_lines) + 1e-6
    on_a_line = np.min(np.abs(pos[:, 1:2] - np.asarray(search.y_lines)[None, :]), axis=1) < 1e-6
    along_x = np.abs(vel[:, 0]) > 1e-3
    assert np.all(on_a_line[along_x])            # moving along x only on the y-lines
    np.testing.assert_allclose(vel[[0, -1]], 0.0, atol=1e-9)
    np.testing.assert_allclose(pos[:, 2], search.altitude, atol=1e-9)
    np.testing.assert_allclose(yaw, 0.3, atol=1e-12)
    speed = np.linalg.norm(vel, axis=1)
    path = np.sum(np.linalg.norm(np.diff(pos, axis=0), axis=1))
    assert 0.6 * search.speed < path / ref.duration < 1.1 * search.speed
    assert speed.max() < 1.5 * search.speed
    # Past the end a search reference holds its final corner.
    np.testing.assert_allclose(ref.position_many([ref.t_end + 3.0])[0], corners[-1], atol=1e-9)
