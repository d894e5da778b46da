"""Piecewise-polynomial minimum-derivative QPs (2.4)-(2.12), pure numpy; the inequality-
constrained ones solved exactly (`least_distance`) or by Drake's OSQP (`ReducedQp`).

Each of the m segments is a polynomial of order n in *normalised local time* s = (t - t_j-1) / T_j
in [0, 1]: p_j(s) = sum_i c_ij s^i. Coefficients then all carry the units of the flat output and
stay O(1) whatever the segment length, which keeps H and the constraint rows well conditioned
(global time t^i, as printed in (2.4), reaches 10^7 for t = 10 s and n = 7). In this time
d^p/dt^p = T^-p d^p/ds^p, and the integral formula of section 2.3 becomes exact per segment:

  int_0^T (p^(k)(t))^2 dt = T^(1-2k) sum_i,l  i! l! / ((i-k)! (l-k)!) / (i+l-2k+1) c_i c_l.

(The thesis code scales the off-diagonal terms by an extra 0.5; that is not the integral.)
Continuity (2.10)-(2.11)/(4.13)-(4.14) is imposed on every derivative p = 0..k at each knot,
boundary conditions (2.8)-(2.9)/(4.11)-(4.12) on the derivatives given, waypoints (2.7) on
position at the interior knots. A whole problem is D identical axes (x, y, z) sharing H and the
equality structure, so the decision vector is [axis 0 (m (n+1)), axis 1, ...].
"""

from __future__ import annotations

import dataclasses
import time
from math import factorial
from typing import Optional, Sequence

import numpy as np

from vioquad_drake.planning.least_distance import SOLVED, least_distance

# A falling-factorial table i! / (i - p)! for the orders used (n <= 12).
_MAX_ORDER = 16
_FALLING = np.array([[factorial(i) / factorial(i - p) if i >= p else 0.0
                      for i in range(_MAX_ORDER + 1)] for p in range(_MAX_ORDER + 1)])


def basis(order: int, p: int, s) -> np.ndarray:
    """d^p/ds^p of [1, s, ..., s^n] at s (N,) -> (N, n+1)."""
    s = np.atleast_1d(np.asarray(s, dtype=float))
    out = np.zeros((len(s), order + 1))
    if p <= order:
        # Powers by repeated products (np.vander), several times faster than float pow.
        out[:, p:] = _FALLING[p, p: order + 1] * np.vander(s, order + 1 - p, increasing=True)
    return out


def unit_gram(order: int, k: int) -> np.ndarray:
    """G with c' G c = int_0^1 (d^k/ds^k sum c_i s^i)^2 ds (exact)."""
    i = np.arange(order + 1)
    f = _FALLING[k, : order + 1]
    denom = i[:, None] + i[None, :] - 2 * k + 1
    with np.errstate(divide="ignore", invalid="ignore"):
        G = np.where((i[:, None] >= k) & (i[None, :] >= k),
                     np.outer(f, f) / np.where(denom > 0, denom, 1), 0.0)
    return G


def gram_matrix(order: int, k: int, duration: float) -> np.ndarray:
    """H of one segment of duration T in normalised time: int_0^T (p^(k)(t))^2 dt = c' H c."""
    return unit_gram(order, k) * duration ** (1 - 2 * k)


@dataclasses.dataclass
class PiecewiseLayout:
    """Breaks and order of a piecewise polynomial; maps times to segments and rows."""
    breaks: np.ndarray
    order: int

    def __post_init__(self):
        self.breaks = np.asarray(self.breaks, dtype=float)
        self.durations = np.diff(self.breaks)
        if len(self.breaks) < 2 or np.any(self.durations <= 0):
            raise ValueError(f"breaks must increase, got {self.breaks}")
        self.segments = len(self.durations)
        self.n_coef = self.order + 1
        self.axis_size = self.segments * self.n_coef

    def locate(self, times):
        """Segment index (N,) and normalised time s (N,) of each time (clamped to the span)."""
        t = np.clip(np.atleast_1d(np.asarray(times, dtype=float)), self.breaks[0], self.breaks[-1])
        j = np.clip(np.searchsorted(self.breaks, t, side="right") - 1, 0, self.segments - 1)
        return j, (t - self.breaks[j]) / self.durations[j]

    def rows(self, times, p: int, scale: float = 1.0) -> np.ndarray:
        """(N, m (n+1)): row @ c_axis = scale * d^p/dt^p at each time."""
        j, s = self.locate(times)
        B = basis(self.order, p, s) * (scale / self.durations[j] ** p)[:, None]
        out = np.zeros((len(j), self.axis_size))
        cols = j[:, None] * self.n_coef + np.arange(self.n_coef)
        np.put_along_axis(out, cols, B, axis=1)
        return out

    def local_basis(self, times, p: int):
        """Segment (N,) and the d^p/dt^p row of that segment's n+1 coefficients (N, n+1)."""
        j, s = self.locate(times)
        return j, basis(self.order, p, s) / self.durations[j][:, None] ** p

    def evaluate(self, coefficients, times, p: int = 0) -> np.ndarray:
        """d^p/dt^p of the polynomial (D, m, n+1) at times (N,) -> (N, D)."""
        C = np.asarray(coefficients, dtype=float)
        j, s = self.locate(times)
        B = basis(self.order, p, s) / self.durations[j][:, None] ** p
        return np.einsum("ni,dni->nd", B, C[:, j, :])

    def sampler(self, times, orders=(0, 1, 2, 3)) -> "Sampler":
        return Sampler(self, times, orders)

    def cost_matrix(self, k: int) -> np.ndarray:
        """Block-diagonal H of one axis: int (p^(k))^2 dt over all segments (exact)."""
        G = unit_gram(self.order, k)
        H = np.zeros((self.axis_size, self.axis_size))
        for j, T in enumerate(self.durations):
            sl = slice(j * self.n_coef, (j + 1) * self.n_coef)
            H[sl, sl] = G * T ** (1 - 2 * k)
        return H

    def to_piecewise_polynomial(self, coefficients):
        """Drake PiecewisePolynomial (D rows) over the breaks, in Drake's local time t - t_j."""
        from pydrake.polynomial import Polynomial
        from pydrake.trajectories import PiecewisePolynomial
        C = np.asarray(coefficients, dtype=float)
        local = C * self.durations[None, :, None] ** -np.arange(self.n_coef)
        segments = [np.array([[Polynomial(local[d, j])] for d in range(C.shape[0])], dtype=object)
                    for j in range(self.segments)]
        return PiecewisePolynomial(segments, list(self.breaks))


class Sampler:
    """Evaluation on one layout at fixed times: the segment lookup and the basis rows are done
    once, so re-evaluating new coefficients there is one einsum."""

    def __init__(self, layout: PiecewiseLayout, times, orders=(0, 1, 2, 3)):
        self.times = np.atleast_1d(np.asarray(times, dtype=float))
        self.seg, s = layout.locate(self.times)
        scale = layout.durations[self.seg][:, None]
        self.B = {p: basis(layout.order, p, s) / scale ** p for p in orders}

    def __call__(self, coefficients, p: int = 0) -> np.ndarray:
        """d^p/dt^p of C (D, m, n+1) at the times -> (N, D)."""
        C = np.asarray(coefficients)
        return np.einsum("ni,dni->nd", self.B[p], C[:, self.seg, :])


@dataclasses.dataclass
class Boundary:
    """Fixed derivatives at one end: {p: value (D,)}. Derivatives not listed are free."""
    values: dict


def equality_constraints(layout: PiecewiseLayout, k_cont: int, start: Boundary, end: Boundary,
                         waypoints: Optional[np.ndarray] = None, dims: int = 3):
    """(A_axis, b (D, rows)): continuity of derivatives 0..k_cont at interior knots, boundary
    conditions, and position waypoints (D, m-1) at the interior knots if given.

    Rows are scaled by T_ref^p (T_ref the mean segment duration) so that all are O(1)."""
    T_ref = float(np.mean(layout.durations))
    rows, rhs = [], []
    knots = layout.breaks[1:-1]
    for p in range(k_cont + 1):
        if len(knots) == 0:
            break
        # Left segment at s = 1 minus right segment at s = 0, for each interior knot.
        left = np.zeros((len(knots), layout.axis_size))
        for idx in range(len(knots)):
            j = idx
            Tl, Tr = layout.durations[j], layout.durations[j + 1]
            left[idx, j * layout.n_coef:(j + 1) * layout.n_coef] = (
                basis(layout.order, p, [1.0])[0] * (T_ref / Tl) ** p)
            left[idx, (j + 1) * layout.n_coef:(j + 2) * layout.n_coef] = (
                -basis(layout.order, p, [0.0])[0] * (T_ref / Tr) ** p)
        rows.append(left)
        rhs.append(np.zeros((dims, len(knots))))
    for boundary, t in ((start, layout.breaks[0]), (end, layout.breaks[-1])):
        for p, value in sorted(boundary.values.items()):
            rows.append(layout.rows([t], p, scale=T_ref ** p))
            rhs.append(np.asarray(value, dtype=float).reshape(dims, 1) * T_ref ** p)
    if waypoints is not None and len(knots):
        rows.append(layout.rows(knots, 0))
        rhs.append(np.asarray(waypoints, dtype=float).reshape(dims, len(knots)))
    return np.vstack(rows), np.hstack(rhs)


def equality_rhs(layout: PiecewiseLayout, k_cont: int, start: Boundary, end: Boundary,
                 waypoints=None, dims: int = 3, T_ref=None) -> np.ndarray:
    """The right-hand side b (D, rows) of `equality_constraints`, without building A."""
    T_ref = float(np.mean(layout.durations)) if T_ref is None else T_ref
    cols = [np.zeros((dims, (k_cont + 1) * (layout.segments - 1)))]
    for boundary in (start, end):
        for p, value in sorted(boundary.values.items()):
            cols.append(np.asarray(value, dtype=float).reshape(dims, 1) * T_ref ** p)
    if waypoints is not None and layout.segments > 1:
        cols.append(np.asarray(waypoints, dtype=float).reshape(dims, layout.segments - 1))
    return np.hstack(cols)


@dataclasses.dataclass
class LocalRows:
    """Inequality rows A x <= ub that each touch one segment: row r is
    sum_d coef[r, d] . c[d, seg[r]] <= ub[r] (the FOV rows are all of this form)."""
    seg: np.ndarray        # (R,)
    coef: np.ndarray       # (R, D, n+1)
    ub: np.ndarray         # (R,)

    @staticmethod
    def stack(parts: Sequence["LocalRows"]) -> "LocalRows":
        parts = [p for p in parts if len(p.ub)]
        if not parts:
            return LocalRows(np.zeros(0, int), np.zeros((0, 3, 1)), np.zeros(0))
        return LocalRows(np.concatenate([p.seg for p in parts]),
                         np.concatenate([p.coef for p in parts]),
                         np.concatenate([p.ub for p in parts]))

    def __len__(self):
        return len(self.ub)

    def residual(self, C) -> np.ndarray:
        """A x - ub for coefficients C (D, m, n+1): > 0 where violated."""
        return np.einsum("rdi,rdi->r", self.coef, np.asarray(C)[:, self.seg, :].transpose(1, 0, 2)) - self.ub


_BASIS_CACHE: "dict" = {}
_BASIS_CACHE_SIZE = 32


class ReducedBasis:
    """The equality constraints of one axis eliminated exactly, the remainder whitened by H.

    Every x with A x = b is x = x0 + N z, where x0 is the equality-constrained optimum (the KKT
    solve), the columns of Z span null(A) and N = Z L^-T with L L' = Z' H Z. Then
    x' H x = x0' H x0 + z' z: the objective is the identity, which is what lets OSQP's ADMM
    converge in tens of iterations where the raw monomial coefficients (Hilbert-like H) take
    thousands. H must be positive definite on null(A) (true for min-snap with enough boundary
    conditions or waypoints); otherwise LinAlgError.

    The factorisations depend only on the structure (order, k, the ratios of the segment
    durations, which derivatives are fixed), not on the boundary values or the overall time
    scale: x0 = K b and N = N_1 T_ref^(k - 1/2), with K and N_1 cached. Plans at run time then
    do no LAPACK work (which also keeps them clear of OpenBLAS thread contention)."""

    def __init__(self, layout: PiecewiseLayout, k: int, start: Boundary, end: Boundary,
                 waypoints=None, dims: int = 3):
        T_ref = float(np.mean(layout.durations))
        b = equality_rhs(layout, k, start, end, waypoints, dims, T_ref)
        ratios = np.round(layout.durations / T_ref, 12)
        key = (layout.order, k, dims, ratios.tobytes(), tuple(sorted(start.values)),
               tuple(sorted(end.values)), waypoints is not None)
        ops = _BASIS_CACHE.get(key)
        if ops is None:
            # The same rows on the unit-mean-duration layout: identical up to rounding.
            unit = PiecewiseLayout(np.concatenate([[0.0], np.cumsum(ratios)]), layout.order)
            A, _ = equality_constraints(unit, k, start, end, waypoints, dims)
            ops = self._factor(unit.cost_matrix(k), A)
            if len(_BASIS_CACHE) >= _BASIS_CACHE_SIZE:
                _BASIS_CACHE.pop(next(iter(_BASIS_CACHE)))
            _BASIS_CACHE[key] = ops
        K, N1 = ops
        self.layout = layout
        self.x0 = b @ K.T                                       # (D, axis size)
        self.N = N1 * T_ref ** (k - 0.5)
        self.dims = dims
        self._N3 = self.N.reshape(layout.segments, layout.n_coef, -1)

    @staticmethod
    def _factor(H: np.ndarray, A: np.ndarray):
        n, r = H.shape[0], A.shape[0]
        KKT = np.zeros((n + r, n + r))
        KKT[:n, :n] = 2.0 * H / max(float(np.max(np.abs(np.diag(H)))), 1e-300)
        KKT[:n, n:] = A.T
        KKT[n:, :n] = A
        rhs = np.zeros((n + r, r))
        rhs[n:] = np.eye(r)
        try:
            K = np.linalg.solve(KKT, rhs)[:n]                   # x0 = K b
        except np.linalg.LinAlgError:                           # dependent rows (consistent)
            K = np.linalg.lstsq(KKT, rhs, rcond=None)[0][:n]
        _, sv, Vt = np.linalg.svd(A)
        rank = int(np.sum(sv > sv[0] * 1e-10)) if len(sv) else 0
        Z = Vt[rank:].T
        N1 = np.linalg.solve(np.linalg.cholesky(Z.T @ H @ Z), Z.T).T if Z.shape[1] else Z
        return K, N1

    @property
    def reduced_size(self) -> int:
        return self.N.shape[1] * self.dims

    def coefficients(self, z=None) -> np.ndarray:
        """C (D, m, n+1) for reduced coordinates z (D r,), or the unconstrained optimum."""
        x = self.x0 if z is None else self.x0 + np.asarray(z).reshape(self.dims, -1) @ self.N.T
        return x.reshape(self.dims, self.layout.segments, self.layout.n_coef)

    def reduce(self, rows: LocalRows, return_scale: bool = False):
        """LocalRows over the coefficients -> G z <= h over z, rows normalised to unit length
        (OSQP's ADMM is happiest with comparable rows); with `return_scale` also each row's
        length before (residuals / scale are in the units of OSQP's tolerance)."""
        r = self.N.shape[1]
        R = len(rows)
        G = np.empty((R, self.dims, r))
        x0 = self.x0.reshape(self.dims, self.layout.segments, self.layout.n_coef)
        # Rows come in runs of one segment: each run is one matrix product with its segment's
        # basis (a tall-skinny one, which OpenBLAS runs on one thread), not a copy of the basis
        # gathered per row.
        n1 = self.layout.n_coef
        cut = np.flatnonzero(np.diff(rows.seg)) + 1
        for a, b in zip(np.concatenate([[0], cut]), np.concatenate([cut, [R]])):
            G[a:b] = (rows.coef[a:b].reshape(-1, n1) @ self._N3[rows.seg[a]]).reshape(b - a,
                                                                                    self.dims, r)
        h = rows.ub - np.einsum("rdi,rdi->r", rows.coef, x0[:, rows.seg].transpose(1, 0, 2))
        G = G.reshape(R, self.dims * r)
        scale = np.sqrt(np.einsum("ij,ij->i", G, G))
        scale = np.where(scale > 1e-12, scale, 1.0)
        if return_scale:
            return G / scale[:, None], h / scale, scale
        return G / scale[:, None], h / scale


# OSQP v1 through Drake; Drake re-runs OSQP's setup (scaling, KKT factorisation) on every
# Solve and does not warm start it. Tuned on the sampled FOV QPs of the landing tests (22
# problems, reference solutions at eps 1e-8): in the whitened coordinates (unit Hessian, unit
# rows) Ruiz scaling only costs setup time, a fixed rho of 10-30 with over-relaxation 1.8 took
# the fewest iterations (mean about 180; adaptive rho refactors and took more), and checking
# termination every 5 iterations stops sooner. The densely sampled rows are nearly parallel
# where a constraint binds over an interval, which is what keeps ADMM at ~200 iterations.
# eps 2e-3 leaves iterates within about 2 % of the optimum; polishing makes them exact when it
# identifies the active set. The exact projection check after every solve, not the solver
# tolerance, decides whether a plan keeps the pad in view.
OSQP_OPTIONS = {"eps_abs": 2e-3, "eps_rel": 2e-3, "max_iter": 600, "rho": 10.0,
                "adaptive_rho": 0, "alpha": 1.8, "scaling": 0, "check_termination": 5,
                "polishing": 1, "polish_refine_iter": 3, "verbose": 0}


@dataclasses.dataclass
class QpResult:
    z: Optional[np.ndarray]       # usable iterate (converged, or at the iteration limit)
    converged: bool
    status: str
    build_ms: float
    solve_ms: float
    iterations: int = 0
    osqp_ms: float = 0.0          # OSQP's own setup + solve + polish time


class ReducedQp:
    """min |z|^2 s.t. G z <= h as a Drake MathematicalProgram solved by OSQP: the landing QP
    (4.10)-(4.16) in the coordinates of `ReducedBasis`. Built once per plan; `solve` replaces
    the inequality block (re-solves after tightening reuse the program).

    An iterate at the iteration limit is still returned: in these coordinates every z meets
    the boundary conditions and continuity exactly, so it is a valid trajectory, and the
    caller checks the FOV on it. Infeasibility (primal or dual) returns z = None."""

    tolerance = OSQP_OPTIONS["eps_abs"]
    last = None           # no multipliers kept

    def __init__(self, size: int, options=None):
        from pydrake.solvers import MathematicalProgram, OsqpSolver, SolverOptions
        start = time.perf_counter()
        self.prog = MathematicalProgram()
        self.z = self.prog.NewContinuousVariables(size, "z")
        # Drake's quadratic cost is 1/2 z' Q z.
        self.prog.AddQuadraticCost(2.0 * np.eye(size), np.zeros(size), self.z, is_convex=True)
        self._inequality = None
        self._solver = OsqpSolver()
        self._options = SolverOptions()
        for key, value in {**OSQP_OPTIONS, **(options or {})}.items():
            self._options.SetOption(OsqpSolver.id(), key, value)
        self.build_ms = (time.perf_counter() - start) * 1e3

    def solve(self, G, h) -> QpResult:
        from pydrake.solvers import SolutionResult
        start = time.perf_counter()
        if self._inequality is not None:
            self.prog.RemoveConstraint(self._inequality)
        self._inequality = self.prog.AddLinearConstraint(G, np.full(len(h), -np.inf), h, self.z)
        build_ms = (time.perf_counter() - start) * 1e3
        start = time.perf_counter()
        result = self._solver.Solve(self.prog, None, self._options)
        solve_ms = (time.perf_counter() - start) * 1e3
        details = result.get_solver_details()
        status = result.get_solution_result()
        converged = result.is_success()
        z = None
        if converged or status == SolutionResult.kIterationLimit:
            z = result.GetSolution(self.z)
            if not np.all(np.isfinite(z)):
                z, converged = None, False
        return QpResult(z=z, converged=converged, status=str(status).split(".")[-1],
                        build_ms=build_ms, solve_ms=solve_ms, iterations=int(details.iter),
                        osqp_ms=1e3 * (details.setup_time + details.solve_time
                                       + details.polish_time))


class LeastDistanceQp:
    """min |z|^2 s.t. G z <= h solved exactly (`least_distance`, Lawson-Hanson NNLS): the
    landing QP's default solver (`planner.qp_solver: nnls`). Same interface as `ReducedQp`;
    `last` keeps the newest answer (multipliers, or Farkas's certificate when infeasible)."""

    tolerance = 1e-5      # a solution's unit rows hold to ~1e-9; accepted ones by 1.25x this

    def __init__(self, size: int, options=None):
        self.size, self.build_ms, self.last = size, 0.0, None

    def solve(self, G, h) -> QpResult:
        start = time.perf_counter()
        self.last = least_distance(G, h)
        return QpResult(z=self.last.z, converged=self.last.status == SOLVED,
                        status=self.last.status, build_ms=0.0,
                        solve_ms=(time.perf_counter() - start) * 1e3)


QP_SOLVERS = {"nnls": LeastDistanceQp, "osqp": ReducedQp}


def min_snap_through(breaks: Sequence[float], start: Boundary, end: Boundary,
                     waypoints=None, order: int = 7, k: int = 4, dims: int = 3):
    """Unconstrained min-k-th-derivative piecewise polynomial (no inequalities: the optimum is
    the KKT solve). Returns (layout, C (D, m, n+1)). The search trajectory and yaw use it."""
    layout = PiecewiseLayout(np.asarray(breaks, dtype=float), order)
    return layout, ReducedBasis(layout, k, start, end, waypoints, dims).coefficients()
