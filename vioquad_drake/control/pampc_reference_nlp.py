"""The PAMPC NLP (4.20)-(4.21) solved to convergence with Drake's MathematicalProgram.

The reference for the RTI controller: the same nodes, RK4 multiple-shooting constraints, cost
and bounds as `pampc_problem`, handed to IPOPT (or SNOPT). The tracking terms are quadratic
costs; the dynamics defects and the perception term are nonlinear bindings whose gradients
come from the analytic Jacobians (so no Python autodiff runs through RK4). The quaternion
sign of each node's reference is fixed from the initial guess (the RTI aligns it at every
linearisation; near the reference the two agree).
"""

from __future__ import annotations

import dataclasses
import functools
import time

import numpy as np
from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.solvers import IpoptSolver, MathematicalProgram, SnoptSolver, SolverOptions

from vioquad_drake.control.pampc_problem import (NU, NX, PERCEPTION_STATE_INDICES, HorizonData,
                                                 PampcProblem, discrete_jacobian_masks,
                                                 disturbance_increment, initial_guess,
                                                 perception_residual, rk4_jacobians, total_cost)
from vioquad_drake.core.errors import SolverError
from vioquad_drake.core.rotations import aligned_reference_quaternions


@dataclasses.dataclass
class NlpSolution:
    x: np.ndarray          # (N+1, 10)
    u: np.ndarray          # (N, 4)
    cost: float            # (4.20) at the solution, as `pampc_problem.total_cost`
    success: bool
    solver: str
    solve_time_s: float    # wall time of Solve() alone
    max_defect: float      # largest |RK4(x_i, u_i) - x_{i+1}|


def _is_autodiff(z) -> bool:
    return z.dtype == object


def _chain(value, J, z):
    """value with derivatives J dz: skips the product when z are the plain variables."""
    grad = ExtractGradient(z)
    if grad.shape == (J.shape[1], J.shape[1]) and np.array_equal(grad, np.eye(J.shape[1])):
        return InitializeAutoDiff(value, J)
    return InitializeAutoDiff(value, J @ grad)


def _defect_function(problem: PampcProblem, data: HorizonData):
    """[x_0..x_N, u_0..u_{N-1}] -> RK4(x_i, u_i) - x_{i+1} for all i (10 N), values or
    AutoDiffXd, in one vectorised evaluation."""
    N = problem.horizon
    n_x = NX * (N + 1)
    rows = np.arange(NX)
    increment = disturbance_increment(data.accel_W, problem.dt)

    def defect(z):
        zv = ExtractValue(z).ravel() if _is_autodiff(z) else np.asarray(z, dtype=float)
        x = zv[:n_x].reshape(N + 1, NX)
        u = zv[n_x:].reshape(N, NU)
        x_next, Ad, Bd = rk4_jacobians(x[:-1], u, problem.dt, problem.gravity)
        value = (x_next + increment - x[1:]).ravel()
        if not _is_autodiff(z):
            return value
        J = np.zeros((NX * N, len(zv)))
        for i in range(N):
            r = NX * i + rows
            J[r, NX * i:NX * (i + 1)] = Ad[i]
            J[r, NX * (i + 1):NX * (i + 2)] = -np.eye(NX)
            J[r, n_x + NU * i:n_x + NU * (i + 1)] = Bd[i]
        return _chain(value, J, z).ravel()
    return defect


@functools.lru_cache(maxsize=None)
def defect_sparsity(N: int) -> tuple:
    """(row, column) of every entry of the defects' Jacobian that can be nonzero, the columns
    ordered [x_0..x_N, u_0..u_{N-1}] as `_defect_function`'s argument: defect i reads x_i
    (Ad's structural nonzeros), x_{i+1} (-I) and u_i (Bd's)."""
    mask_A, mask_B = discrete_jacobian_masks()
    n_x = NX * (N + 1)
    a_rows, a_cols = np.nonzero(mask_A)
    b_rows, b_cols = np.nonzero(mask_B)
    pairs = []
    for i in range(N):
        r0 = NX * i
        pairs += [(r0 + r, NX * i + c) for r, c in zip(a_rows, a_cols)]
        pairs += [(r0 + r, NX * (i + 1) + r) for r in range(NX)]
        pairs += [(r0 + r, n_x + NU * i + c) for r, c in zip(b_rows, b_cols)]
    return tuple((int(r), int(c)) for r, c in pairs)


def _perception_function(problem: PampcProblem, data: HorizonData):
    """The perception sum over all nodes from their positions and quaternions (N+1, 7)."""
    weight = data.w_perception * problem.stage_scale

    def cost(z):
        zv = ExtractValue(z).ravel() if _is_autodiff(z) else np.asarray(z, dtype=float)
        x = np.zeros((problem.horizon + 1, NX))
        x[:, PERCEPTION_STATE_INDICES] = zv.reshape(-1, len(PERCEPTION_STATE_INDICES))
        s, J = perception_residual(x, data.pad_W, problem.R_BC, problem.p_BC,
                                   target=data.s_target)
        value = float(np.sum(weight * np.sum(s * s, axis=1)))
        if not _is_autodiff(z):
            return value
        grad = 2.0 * weight[:, None] * np.einsum("nk,nki->ni", s, J[:, :, PERCEPTION_STATE_INDICES])
        return _chain(np.array([value]), grad.reshape(1, -1), z)[0, 0]
    return cost


def solve_reference_nlp(problem: PampcProblem, x_hat, data: HorizonData, x_init=None,
                        u_init=None, solver: str = "ipopt", tolerance: float = 1e-7,
                        max_iterations: int = 3000) -> NlpSolution:
    """Solves (4.20) from x_hat to convergence; the guess defaults to the reference."""
    N = problem.horizon
    x_hat = np.asarray(x_hat, dtype=float)
    if x_init is None or u_init is None:
        x_init, u_init = initial_guess(problem, x_hat, data)
    prog = MathematicalProgram()
    X = prog.NewContinuousVariables(N + 1, NX, "x")
    U = prog.NewContinuousVariables(N, NU, "u")
    prog.AddBoundingBoxConstraint(x_hat, x_hat, X[0])
    for i in range(N):
        prog.AddBoundingBoxConstraint(problem.u_min, problem.u_max, U[i])
    zeros = np.zeros(NX * N)
    dynamics = prog.AddConstraint(_defect_function(problem, data), zeros, zeros,
                                  np.concatenate([X.ravel(), U.ravel()]))
    # Defect i reads x_i, u_i and x_{i+1} only: the solver is told so (fewer than 4 % of the
    # Jacobian's entries; SNOPT's solve time halves).
    dynamics.evaluator().SetGradientSparsityPattern(defect_sparsity(N))
    x_ref = data.x_ref.copy()
    x_ref[:, 6:10] = aligned_reference_quaternions(np.asarray(x_init)[:, 6:10], x_ref[:, 6:10])
    scale = problem.stage_scale
    for i in range(N + 1):
        prog.AddQuadraticErrorCost(np.diag(scale[i] * problem.state_weights), x_ref[i], X[i])
    for i in range(N):
        prog.AddQuadraticErrorCost(np.diag(scale[i] * problem.input_weights), data.u_ref[i],
                                   U[i])
    if np.any(data.w_perception > 0.0):
        prog.AddCost(_perception_function(problem, data),
                     X[:, PERCEPTION_STATE_INDICES].ravel())
    prog.SetInitialGuess(X, np.asarray(x_init, dtype=float))
    prog.SetInitialGuess(U, np.asarray(u_init, dtype=float))

    options = SolverOptions()
    if solver == "ipopt":
        engine = IpoptSolver()
        options.SetOption(engine.solver_id(), "tol", tolerance)
        options.SetOption(engine.solver_id(), "constr_viol_tol", tolerance)
        options.SetOption(engine.solver_id(), "max_iter", max_iterations)
    elif solver == "snopt":
        engine = SnoptSolver()
        options.SetOption(engine.solver_id(), "Major optimality tolerance", tolerance)
        options.SetOption(engine.solver_id(), "Major feasibility tolerance", tolerance)
        options.SetOption(engine.solver_id(), "Major iterations limit", max_iterations)
    else:
        raise ValueError(f"solver must be 'ipopt' or 'snopt', got {solver!r}")
    if not engine.available():
        raise SolverError(f"{solver} is not available in this pydrake build")
    start = time.perf_counter()
    result = engine.Solve(prog, None, options)
    elapsed = time.perf_counter() - start
    x, u = result.GetSolution(X), result.GetSolution(U)
    x_next, _, _ = rk4_jacobians(x[:-1], u, problem.dt, problem.gravity)
    x_next += disturbance_increment(data.accel_W, problem.dt)
    return NlpSolution(x=x, u=u, cost=total_cost(problem, x, u, data),
                       success=bool(result.is_success()), solver=solver, solve_time_s=elapsed,
                       max_defect=float(np.max(np.abs(x_next - x[1:]))))
