"""The PAMPC NLP's pure parts: RK4 Jacobians, the projection (4.19), the cost (4.20), the
warm-start shift, the RTI QP on OSQP, and RTI against the converged NLP."""

import types

import numpy as np
import osqp
import pytest
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform, RotationMatrix

from vioquad_drake.control.pampc_problem import (DEPTH_FLOOR, NU, NX, HorizonData, PampcProblem,
                                                 discrete_jacobian_masks, horizon_data,
                                                 initial_guess, model_step, perception_residual,
                                                 perception_target,
                                                 rk4_jacobians, rollout, shift_solution, total_cost,
                                                 trajectory_cost, update_disturbance)
from vioquad_drake.control.pampc_reference_nlp import solve_reference_nlp
from vioquad_drake.control.pampc_rti import RtiSolver
from vioquad_drake.core.rate_model import rk4_step
from vioquad_drake.core.rotations import quat_multiply

from tests.pampc_harness import (CAMERA, LANDING_START, TAU_MAX, default_landing_reference,
                                 pad_estimate, pampc_config)


def random_states(rng, n):
    x = rng.normal(size=(n, NX))
    x[:, 6:10] /= np.linalg.norm(x[:, 6:10], axis=1, keepdims=True)
    u = np.column_stack([rng.uniform(3, 15, n), rng.normal(scale=1.0, size=(n, 3))])
    return x, u


@pytest.fixture(scope="module")
def problem():
    return PampcProblem.from_config(pampc_config(), TAU_MAX, CAMERA, perception=True)


def test_rk4_jacobians_match_finite_differences_of_rk4():
    rng = np.random.default_rng(0)
    x, u = random_states(rng, 5)
    x_next, Ad, Bd = rk4_jacobians(x, u, 0.1)
    eps = 1e-6
    for k in range(5):
        np.testing.assert_allclose(x_next[k], rk4_step(x[k], u[k], 0.1), atol=1e-14)
        A_fd = np.column_stack([(rk4_step(x[k] + eps * e, u[k], 0.1)
                                 - rk4_step(x[k] - eps * e, u[k], 0.1)) / (2 * eps)
                                for e in np.eye(NX)])
        B_fd = np.column_stack([(rk4_step(x[k], u[k] + eps * e, 0.1)
                                 - rk4_step(x[k], u[k] - eps * e, 0.1)) / (2 * eps)
                                for e in np.eye(NU)])
        np.testing.assert_allclose(Ad[k], A_fd, atol=1e-7)
        np.testing.assert_allclose(Bd[k], B_fd, atol=1e-7)


def test_jacobian_sparsity_masks_cover_every_nonzero():
    mask_A, mask_B = discrete_jacobian_masks()
    rng = np.random.default_rng(3)
    x, u = random_states(rng, 50)
    _, Ad, Bd = rk4_jacobians(x, u, 0.05)
    assert not np.any(Ad[:, ~mask_A]) and not np.any(Bd[:, ~mask_B])
    # Structure the QP relies on: quaternions and velocities never depend on position.
    assert not mask_A[3:10, 0:3].any()
    assert mask_A.sum() < NX * NX


def test_the_nlps_defect_sparsity_covers_every_nonzero_of_its_jacobian(problem):
    """The pattern the reference NLP hands its solver: the defects' autodiff Jacobian at random
    states and inputs has no nonzero outside it (a missing entry would be taken as zero)."""
    from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff
    from vioquad_drake.control.pampc_reference_nlp import _defect_function, defect_sparsity
    N = problem.horizon
    data = horizon_data(problem, default_landing_reference(), 1.0, pad_estimate(), True)
    data.accel_W = np.array([0.2, -0.1, 0.3])
    pattern = np.zeros((NX * N, NX * (N + 1) + NU * N), dtype=bool)
    rows, cols = zip(*defect_sparsity(N))
    pattern[rows, cols] = True
    rng = np.random.default_rng(5)
    for _ in range(3):
        x, u = random_states(rng, N + 1)
        z = InitializeAutoDiff(np.concatenate([x.ravel(), u[:N].ravel()]))
        J = ExtractGradient(_defect_function(problem, data)(z.ravel()))
        assert not np.any(J[~pattern]), np.argwhere((J != 0) & ~pattern)[:5]
        assert np.count_nonzero(J) > 0.8 * pattern.sum()   # the pattern is not padded out


def test_perception_residual_is_the_normalised_projection_of_4_19(problem):
    rng = np.random.default_rng(1)
    x, _ = random_states(rng, 6)
    # Tilted up to ~20 deg, so that the camera looks down at the pad.
    x[:, 6:10] = np.column_stack([np.ones(6), 0.2 * rng.normal(size=(6, 3))])
    x[:, 6:10] /= np.linalg.norm(x[:, 6:10], axis=1, keepdims=True)
    x[:, 2] = 2.0 + rng.uniform(size=6)      # well above the pad: depth beyond the guard
    pad = np.array([0.3, -0.2, 0.0])
    s, _ = perception_residual(x, np.tile(pad, (6, 1)), problem.R_BC, problem.p_BC)
    for k in range(6):
        # Independently, with Drake's transforms: p_C = X_WC^-1 p_W.
        X_WB = RigidTransform(RotationMatrix(Quaternion(x[k, 6:10])), x[k, 0:3])
        p_C = (X_WB @ CAMERA.X_BC).inverse() @ pad
        assert p_C[2] > 1.0
        np.testing.assert_allclose(s[k], p_C[:2] / p_C[2], rtol=2e-3)
        u_px, v_px, _ = CAMERA.project(pad, X_WB)
        K = CAMERA.intrinsics
        np.testing.assert_allclose([u_px, v_px], [K.cx + K.fx * s[k, 0], K.cy + K.fy * s[k, 1]],
                                   atol=0.5)


def test_pad_straight_below_the_camera_is_at_the_principal_point(problem):
    x = np.zeros((1, NX))
    x[0, 6] = 1.0
    x[0, 0:3] = [1.0, 2.0, 1.5]
    pad = x[:, 0:3] + [0.0, 0.0, -1.5]      # under the body centre, so under the camera
    s, _ = perception_residual(x, pad, problem.R_BC, problem.p_BC)
    np.testing.assert_allclose(s, 0.0, atol=1e-12)


def test_the_perception_target_is_the_view_from_the_landing_pose(problem):
    """The residual is measured from where the pad is seen from the landing pose (level,
    the body right above the pad): the image centre for the scenario's mount, on the body's
    z axis; for the thesis's 0.108 m forward mount the point Drake's transforms put the pad at
    from there, at any yaw, so that a body over the pad has no perception cost."""
    from vioquad_drake.core.camera_model import down_camera_mount
    from vioquad_drake.core.rotations import yaw_to_quat
    heights = np.array([0.3, 0.8, 1.5, 3.0])
    np.testing.assert_allclose(perception_target(heights, problem.R_BC, problem.p_BC), 0.0,
                               atol=1e-15)
    offset = type(CAMERA)(CAMERA.intrinsics, down_camera_mount((0.108, 0.0, 0.0)))
    target = perception_target(heights, offset.R_BC, offset.p_BC)
    pad = np.array([4.0, 4.0, 0.0])
    for yaw in (0.0, 1.1, -2.5):
        x = np.zeros((len(heights), NX))
        x[:, 0:3] = pad + np.column_stack([np.zeros((len(heights), 2)), heights])
        x[:, 6:10] = yaw_to_quat(yaw)
        s, _ = perception_residual(x, np.tile(pad, (len(heights), 1)), offset.R_BC,
                                   offset.p_BC, target=target)
        np.testing.assert_allclose(s, 0.0, atol=1e-12)
        for k in np.flatnonzero(heights >= 0.8):      # depth beyond the guard: s = p_C / z
            X_WB = RigidTransform(RotationMatrix(Quaternion(x[k, 6:10])), x[k, 0:3])
            p_C = (X_WB @ offset.X_BC).inverse() @ pad
            np.testing.assert_allclose(target[k], p_C[:2] / p_C[2], rtol=2e-3, atol=1e-12)
            assert np.linalg.norm(target[k]) > 0.108 / heights[k] * 0.95


def test_perception_jacobian_matches_finite_differences(problem):
    rng = np.random.default_rng(2)
    x, _ = random_states(rng, 4)
    pad = rng.normal(size=(4, 3)) + [0, 0, -2.0]
    _, J = perception_residual(x, pad, problem.R_BC, problem.p_BC)
    eps = 1e-6
    for k in range(4):
        J_fd = np.column_stack([
            (perception_residual(x[k] + eps * e, pad[k], problem.R_BC, problem.p_BC)[0]
             - perception_residual(x[k] - eps * e, pad[k], problem.R_BC, problem.p_BC)[0])
            / (2 * eps) for e in np.eye(NX)])
        np.testing.assert_allclose(J[k], J_fd, atol=1e-6)


def test_pad_beside_or_behind_the_camera_gives_a_bounded_residual(problem):
    x = np.zeros((5, NX))
    x[:, 6] = 1.0
    # The camera points down: pads level with it, above it and far behind it.
    pads = np.array([[2.0, 0.0, -0.05], [0.0, 2.0, -0.05], [1.0, 1.0, 3.0], [0.5, 0.0, 100.0],
                     [0.3, 0.0, -0.06]])
    s, J = perception_residual(x, pads, problem.R_BC, problem.p_BC)
    assert np.all(np.isfinite(s)) and np.all(np.isfinite(J))
    lateral = np.linalg.norm(pads[:, :2], axis=1)
    assert np.all(np.linalg.norm(s, axis=1) <= lateral / DEPTH_FLOOR + 1e-9)
    # Smooth through zero depth: no jump between just in front and just behind.
    near = np.zeros((2, NX))
    near[:, 6] = 1.0
    s_near, _ = perception_residual(near, [[0.1, 0, -0.0499], [0.1, 0, -0.0501]],
                                    problem.R_BC, problem.p_BC)
    assert np.linalg.norm(s_near[0] - s_near[1]) < 1e-3


def test_cost_weights_are_those_of_design_md(problem):
    """One position error at node i costs 500 e^2 exp(-i/N); one thrust error 1 e^2."""
    N = problem.horizon
    x = np.zeros((N + 1, NX))
    x[:, 6] = 1.0
    u = np.tile([9.81, 0.0, 0.0, 0.0], (N, 1))
    data = HorizonData(x.copy(), u.copy(), np.zeros((N + 1, 3)), 0.0)
    x_err = x.copy()
    x_err[5, 0] += 0.1
    assert total_cost(problem, x_err, u, data) == pytest.approx(500 * 0.01 * np.exp(-5 / N))
    u_err = u.copy()
    u_err[0, 2] += 0.2
    assert total_cost(problem, x, u_err, data) == pytest.approx(15 * 0.04)


def test_cost_does_not_see_the_quaternion_sign(problem):
    """q and -q are one attitude: the sign-aligned error is the same for both."""
    rng = np.random.default_rng(4)
    data = horizon_data(problem, default_landing_reference(), 1.0, pad_estimate(), True)
    x = data.x_ref.copy()
    x[:, 6:10] += 0.05 * rng.normal(size=(problem.horizon + 1, 4))
    flipped = x.copy()
    flipped[::2, 6:10] *= -1.0
    assert total_cost(problem, flipped, data.u_ref, data) == pytest.approx(
        total_cost(problem, x, data.u_ref, data), rel=1e-12)


def test_shift_by_one_node_moves_an_exact_rollout_along(problem):
    rng = np.random.default_rng(5)
    N = problem.horizon
    x0 = np.r_[0, 0, 1, 0.5, 0, 0, 1, 0, 0, 0]
    u = np.column_stack([9.81 + 0.3 * rng.normal(size=N), 0.2 * rng.normal(size=(N, 3))])
    x = rollout(x0, u, problem.dt)
    x_s, u_s = shift_solution(problem, x, u, problem.dt)
    np.testing.assert_allclose(x_s[:-1, 0:6], x[1:, 0:6], atol=1e-12)
    np.testing.assert_allclose(x_s[-1], rk4_step(x[-1], u[-1], problem.dt), atol=1e-9)
    np.testing.assert_allclose(u_s[:-1], u[1:], atol=1e-12)
    # A fraction of a node: between the neighbouring nodes.
    x_f, _ = shift_solution(problem, x, u, 0.25 * problem.dt)
    np.testing.assert_allclose(x_f[:-1, 0:3], 0.75 * x[:-1, 0:3] + 0.25 * x[1:, 0:3])


def test_rti_respects_the_input_bounds_when_the_reference_asks_for_more(problem):
    """A reference 20 m away and a feedforward beyond (4.21): the QP's inputs stay inside."""
    N = problem.horizon
    solver = RtiSolver(problem)
    x = np.zeros((N + 1, NX))
    x[:, 6] = 1.0
    x_ref = x.copy()
    x_ref[:, 0:3] = [20.0, -20.0, 30.0]
    u_ref = np.tile([30.0, 5.0, -5.0, 3.0], (N, 1))
    data = HorizonData(x_ref, u_ref, np.zeros((N + 1, 3)), 0.0)
    x_hat = x[0].copy()
    result = solver.solve(x_hat, x, np.tile([9.81, 0, 0, 0], (N, 1)), data, 3)
    assert result.ok
    tol = 1e-4
    assert np.all(result.u >= problem.u_min - tol) and np.all(result.u <= problem.u_max + tol)
    assert result.u[0, 0] > 0.9 * problem.u_max[0]          # it does climb as hard as it can


def test_failed_qp_returns_the_guess_and_says_so(problem):
    N = problem.horizon
    x = np.zeros((N + 1, NX))
    x[:, 6] = 1.0
    u = np.tile([9.81, 0, 0, 0], (N, 1))
    x_ref = x.copy()
    x_ref[:, 0] = 2.0
    data = HorizonData(x_ref, u.copy(), np.zeros((N + 1, 3)), 0.0)
    # OSQP stopped after one ADMM iteration, far from feasible: a genuine solver failure.
    starved = RtiSolver(problem, {"max_iter": 1})
    result = starved.solve(x[0], x_ref, u, data, 3)
    assert not result.ok and "iter" in result.status
    np.testing.assert_array_equal(result.x, x_ref)
    # Non-finite data (a NaN reference) never reaches OSQP.
    data.x_ref[3, 2] = np.nan
    result = RtiSolver(problem).solve(x[0], x, u, data, 3)
    assert not result.ok and result.status == "non-finite QP data"
    # A workspace that reports infeasibility with its certificate as x.
    solver = RtiSolver(problem)
    data.x_ref[3, 2] = 0.0
    real_solve = solver.solver.solve

    def infeasible(raise_error=False):
        res = real_solve(raise_error=raise_error)
        info = types.SimpleNamespace(status_val=osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE,
                                     status="primal infeasible", iter=res.info.iter)
        return types.SimpleNamespace(x=np.full(solver.n_var, 2.1e9), y=res.y, info=info)
    solver.solver.solve = infeasible
    result = solver.solve(x[0], x, u, data, 3)
    assert not result.ok and result.status == "primal infeasible"
    np.testing.assert_array_equal(result.x, x)


def random_start_near(data, rng):
    """The reference's first node perturbed: 0.1 m in position (scaled down with the height
    above the pad below 1 m: near is relative to the pad's distance), 0.2 m/s, ~3 deg."""
    x0 = data.x_ref[0].copy()
    height = x0[2] - data.pad_W[0, 2]
    x0[0:3] += rng.normal(scale=0.1 * float(np.clip(height, 0.2, 1.0)), size=3)
    x0[3:6] += rng.normal(scale=0.2, size=3)
    x0[6:10] = quat_multiply(x0[6:10], np.r_[1.0, rng.normal(scale=0.05, size=3)])
    x0[6:10] /= np.linalg.norm(x0[6:10])
    return x0


def test_disturbance_increment_is_exact_for_rk4_of_the_disturbed_model():
    """RK4 of (2.1) plus a constant acceleration, integrated directly, against rk4_step plus
    the closed-form increment."""
    rng = np.random.default_rng(8)
    x, u = random_states(rng, 3)
    a = np.array([0.4, -0.3, 0.2])
    h = 0.1

    def f(xi, ui):
        from vioquad_drake.core.rate_model import rate_model_dynamics
        return rate_model_dynamics(xi, ui) + np.r_[0, 0, 0, a, 0, 0, 0, 0]
    for xi, ui in zip(x, u):
        k1 = f(xi, ui)
        k2 = f(xi + h / 2 * k1, ui)
        k3 = f(xi + h / 2 * k2, ui)
        k4 = f(xi + h * k3, ui)
        direct = xi + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        np.testing.assert_allclose(model_step(xi, ui, h, accel_W=a), direct, atol=1e-13)


def test_disturbance_observer_converges_to_a_constant_acceleration():
    a_true = np.array([0.5, -0.2, -0.8])
    x = np.r_[0, 0, 1, 0.2, 0, 0, 1, 0, 0, 0]
    u = np.array([9.81, 0.1, 0.0, 0.0])
    a = np.zeros(3)
    dt, tc = 0.02, 0.2
    for k in range(50):
        x_next = model_step(x, u, dt, accel_W=a_true)
        a = update_disturbance(a, x, u, x_next, dt, tc, 3.0)
        x = x_next
    # A first-order filter of the true value: a = a_true (1 - (1 - dt/tc)^k).
    np.testing.assert_allclose(a, a_true * (1 - (1 - dt / tc) ** 50), rtol=1e-9)
    # Never more than the clamp.
    big = update_disturbance(np.zeros(3), x, u, model_step(x, u, dt, accel_W=[50, 0, 0]),
                             dt, dt, 3.0)
    assert np.linalg.norm(big) == pytest.approx(3.0)


@pytest.mark.slow      # by CPU time (> 4 s): make test-fast leaves it out
def test_rti_cost_is_within_one_percent_of_the_converged_nlp(problem):
    """20 random initial states near the landing plan, perception on, and a random constant
    disturbance acceleration (|a| < 0.5 m/s^2, as the observer would supply): K = 3
    Gauss-Newton iterations from a cold start reach the converged optimum's cost within 1 %.
    The RTI cost is that of its inputs on their own rollout (dynamically exact)."""
    reference = default_landing_reference()
    solver = RtiSolver(problem)
    rng = np.random.default_rng(11)
    gaps = []
    for _ in range(20):
        data = horizon_data(problem, reference, rng.uniform(0.0, reference.duration),
                            pad_estimate(), True)
        data.accel_W = rng.uniform(-0.28, 0.28, size=3)
        x0 = random_start_near(data, rng)
        x_guess, u_guess = initial_guess(problem, x0, data)
        result = solver.solve(x0, x_guess, u_guess, data, 3)
        assert result.ok
        optimum = solve_reference_nlp(problem, x0, data, solver="snopt")
        assert optimum.success and optimum.max_defect < 1e-6
        rti_cost = trajectory_cost(problem, x0, result.u, data)
        gaps.append(rti_cost / optimum.cost - 1.0)
    gaps = np.array(gaps)
    assert np.all(gaps > -1e-6), "the converged NLP must not be worse than three iterations"
    assert np.all(gaps < 0.01), f"RTI cost gaps {gaps}"


def test_thrust_bounds_that_cannot_hold_are_refused_with_the_key():
    with pytest.raises(ValueError, match="controller.pampc.tau_min"):
        PampcProblem.from_config(pampc_config(tau_min=20.0), TAU_MAX, CAMERA)


def test_a_moving_pad_is_predicted_along_the_horizon(problem):
    """PadEstimate's constant-velocity model: the pad at node i is where it will be then."""
    from pydrake.math import RigidTransform

    from vioquad_drake.core.port_types import PadEstimate
    pad = PadEstimate(X_WA=RigidTransform([4.0, 4.0, 0.1]), v_W=np.array([0.3, -0.1, 0.0]),
                      t_last=0.9, visible=True, valid=True)
    data = horizon_data(problem, default_landing_reference(), 1.0, pad, True)
    times = 1.0 + problem.dt * np.arange(problem.horizon + 1)
    np.testing.assert_allclose(data.pad_W, [pad.position_at(t) for t in times])
    assert np.all(data.w_perception[:5] == problem.w_perception)
    off = horizon_data(problem, default_landing_reference(), 1.0, pad, False)
    assert np.all(off.w_perception == 0.0)


def test_one_iteration_from_the_shifted_solution_reaches_the_converged_nlp(problem):
    """Pampc's warm step with iterations = 1: along a closed loop on the rate model (2.1) at 50 Hz on the
    landing plan, perception on, each step is one Gauss-Newton iteration from the previous
    solution shifted by the period (OSQP's multipliers carried over), the first from a cold
    start with the cold-start count. At four states on the way, the cost of its inputs on their
    own rollout is within 1e-4 of the converged NLP's from the same state."""
    config = pampc_config(iterations=1)
    reference = default_landing_reference()
    pad = pad_estimate()
    solver = RtiSolver(problem)
    period = 1.0 / config.rate_hz
    steps = int(reference.duration / period)
    picks = {10, steps // 3, 2 * steps // 3, steps - 10}
    x = np.concatenate([LANDING_START, np.zeros(3), [1.0, 0.0, 0.0, 0.0]])
    previous, gaps = None, []
    for k in range(steps):
        data = horizon_data(problem, reference, k * period, pad, True)
        if previous is None:
            result = solver.solve(x, *initial_guess(problem, x, data), data,
                                  config.cold_start_iterations)
        else:
            result = solver.solve(x, *shift_solution(problem, *previous, period), data,
                                  config.iterations)
        assert result.ok
        previous = (result.x, result.u)
        if k in picks:
            optimum = solve_reference_nlp(problem, x, data, solver="snopt")
            assert optimum.success
            gaps.append(trajectory_cost(problem, x, result.u, data) / optimum.cost - 1.0)
        for _ in range(4):                       # the plant: (2.1) in finer RK4 steps
            x = model_step(x, result.u[0], period / 4)
    gaps = np.array(gaps)
    assert np.all(gaps > -1e-6) and np.all(gaps < 1e-4), gaps
