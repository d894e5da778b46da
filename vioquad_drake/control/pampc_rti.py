"""Gauss-Newton real-time iteration for the PAMPC NLP, one sparse QP per iteration on OSQP.

The QP is in the deltas dz = [dx_0..dx_N, du_0..du_{N-1}] about a linearisation point
(x_bar, u_bar):

  min 1/2 dz^T J^T W J dz + (J^T W r)^T dz
  s.t. dx_0 = x_hat - x_bar_0
       dx_{i+1} - Ad_i dx_i - Bd_i du_i = F(x_bar_i, u_bar_i) - x_bar_{i+1}
       u_min - u_bar_i <= du_i <= u_max - u_bar_i                                 (4.21)

Its sparsity never changes (the structural non-zeros of the RK4 Jacobians and of the cost
blocks), so one OSQP workspace is set up once and only its values are updated: every
iteration writes Px, Ax, q, l, u and warm starts from dz = 0 and the previous multipliers.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import osqp
import scipy.sparse as sp

from vioquad_drake.control.pampc_problem import (NU, NX, PERCEPTION_STATE_INDICES, HorizonData,
                                                 PampcProblem, discrete_jacobian_masks,
                                                 disturbance_increment, perception_residual,
                                                 rk4_jacobians)
from vioquad_drake.core.rotations import aligned_reference_quaternions

DEFAULT_OSQP_SETTINGS = dict(eps_abs=1e-5, eps_rel=1e-5, max_iter=500, polishing=False,
                             warm_starting=True, verbose=False, check_termination=10)
_ACCEPTED = (osqp.SolverStatus.OSQP_SOLVED, osqp.SolverStatus.OSQP_SOLVED_INACCURATE)
# An ADMM iterate stopped by the iteration limit is still a usable RTI step (the next
# iteration refines it) when it is nearly primal feasible: defects below 1 cm (or cm/s).
_ACCEPTED_IF_FEASIBLE = (osqp.SolverStatus.OSQP_MAX_ITER_REACHED,
                         osqp.SolverStatus.OSQP_TIME_LIMIT_REACHED)
MAX_PRIMAL_RESIDUAL = 1e-2


@dataclasses.dataclass
class RtiResult:
    x: np.ndarray                 # (N+1, 10) the new solution (the shifted guess on failure)
    u: np.ndarray                 # (N, 4)
    ok: bool
    status: str
    iterations: int               # QPs solved
    qp_iterations: int            # ADMM iterations, summed
    iteration_times: list         # wall seconds per RTI iteration
    linearisation_times: list     # of which building the QP (Jacobians, residuals, assembly)
    jacobian_times: list          # of which the RK4 and projection Jacobians and residuals


def _csc_with_permutation(rows, cols, shape):
    """A CSC pattern and the permutation from entry order to CSC data order."""
    tag = np.arange(1, len(rows) + 1, dtype=float)
    M = sp.coo_matrix((tag, (rows, cols)), shape=shape).tocsc()
    M.sort_indices()
    perm = M.data.astype(np.int64) - 1
    if len(perm) != len(rows):
        raise ValueError("duplicate entries in a QP sparsity pattern")
    return M, perm


def _live_rho(solver: osqp.OSQP) -> float:
    # osqp's Python `settings` keep the rho given to setup; the live one is the C solver's.
    return float(solver._solver.get_settings().rho)


class RtiSolver:
    """The persistent OSQP workspace and the RTI iterations over it."""

    def __init__(self, problem: PampcProblem, osqp_settings: dict | None = None):
        self.problem = problem
        N = problem.horizon
        self.n_x = NX * (N + 1)
        self.n_var = self.n_x + NU * N
        self.n_con = NX * (N + 1) + NU * N
        mask_A, mask_B = discrete_jacobian_masks()
        self._rA, self._cA = np.nonzero(mask_A)
        self._rB, self._cB = np.nonzero(mask_B)
        self._build_constraint_pattern()
        self._build_hessian_pattern()
        settings = dict(DEFAULT_OSQP_SETTINGS)
        settings.update(osqp_settings or {})
        self.settings = settings
        # Set up once at a hover linearisation (values only; the pattern is what matters).
        x = np.zeros((N + 1, NX))
        x[:, 6] = 1.0
        u = np.tile([problem.gravity, 0.0, 0.0, 0.0], (N, 1))
        data = HorizonData(x_ref=x.copy(), u_ref=u.copy(), pad_W=np.zeros((N + 1, 3)),
                           w_perception=problem.w_perception)
        Px, Ax, q, l, up, _ = self._qp_values(x[0], x, u, data)
        self._P.data = Px
        self._A.data = Ax
        self.solver = osqp.OSQP()
        self.solver.setup(self._P, q, self._A, l, up, **settings)
        self._y = np.zeros(self.n_con)
        self._zero = np.zeros(self.n_var)

    # ---- what one solve leaves for the next ------------------------------------------------------

    def warm_start_state(self) -> np.ndarray:
        """[y (n_con), rho]: the multipliers the next QP starts from and OSQP's step size rho
        (adaptive: it persists from one solve to the next). Both change the next result."""
        return np.append(self._y, _live_rho(self.solver))

    def set_warm_start_state(self, warm) -> None:
        """Start the next solve from `warm` (as `warm_start_state` gave it). A caller that keeps
        it in its Context makes each solve a function of that Context, whatever this workspace
        solved last, up to rounding in OSQP's rescaling of the updated data."""
        warm = np.asarray(warm, dtype=float)
        if warm.shape != (self.n_con + 1,):
            raise ValueError(f"RtiSolver: a warm start state has {self.n_con + 1} values "
                             f"(multipliers and rho), got shape {warm.shape}")
        self._y = warm[:-1].copy()
        if warm[-1] != _live_rho(self.solver):
            self.solver.update_settings(rho=float(warm[-1]))

    # ---- fixed sparsity ----------------------------------------------------------------------

    def _build_constraint_pattern(self):
        N, n_x = self.problem.horizon, self.n_x
        i_dyn = np.arange(N)
        rows = [np.arange(NX)]
        cols = [np.arange(NX)]
        rows.append((NX + NX * i_dyn[:, None] + self._rA[None, :]).ravel())     # -Ad_i
        cols.append((NX * i_dyn[:, None] + self._cA[None, :]).ravel())
        rows.append((NX + NX * i_dyn[:, None] + np.arange(NX)[None, :]).ravel())  # +I
        cols.append((NX * (i_dyn[:, None] + 1) + np.arange(NX)[None, :]).ravel())
        rows.append((NX + NX * i_dyn[:, None] + self._rB[None, :]).ravel())     # -Bd_i
        cols.append((n_x + NU * i_dyn[:, None] + self._cB[None, :]).ravel())
        rows.append(NX * (N + 1) + np.arange(NU * N))                             # bounds
        cols.append(n_x + np.arange(NU * N))
        self._A, self._A_perm = _csc_with_permutation(
            np.concatenate(rows), np.concatenate(cols), (self.n_con, self.n_var))
        self._A_ones_head = np.ones(NX)
        self._A_ones_mid = np.ones(NX * N)
        self._A_ones_tail = np.ones(NU * N)

    def _build_hessian_pattern(self):
        N, n_x = self.problem.horizon, self.n_x
        block = np.eye(NX, dtype=bool)
        block[np.ix_(PERCEPTION_STATE_INDICES, PERCEPTION_STATE_INDICES)] = True
        self._pr, self._pc = np.nonzero(np.triu(block))
        i_node = np.arange(N + 1)
        rows = [(NX * i_node[:, None] + self._pr[None, :]).ravel(), n_x + np.arange(NU * N)]
        cols = [(NX * i_node[:, None] + self._pc[None, :]).ravel(), n_x + np.arange(NU * N)]
        self._P, self._P_perm = _csc_with_permutation(
            np.concatenate(rows), np.concatenate(cols), (self.n_var, self.n_var))

    # ---- values ------------------------------------------------------------------------------

    def _qp_values(self, x_hat, x, u, data: HorizonData):
        """Px, Ax (CSC data order), q, l, u of the QP linearised at (x, u), and the wall time
        of the Jacobians and residuals in it."""
        pb = self.problem
        N = pb.horizon
        scale = pb.stage_scale
        start = time.perf_counter()
        x_next, Ad, Bd = rk4_jacobians(x[:-1], u, pb.dt, pb.gravity)
        jacobian_time = time.perf_counter() - start
        x_next = x_next + disturbance_increment(data.accel_W, pb.dt)
        # Cost: diagonal tracking terms plus the Gauss-Newton perception block.
        x_ref = data.x_ref.copy()
        x_ref[:, 6:10] = aligned_reference_quaternions(x[:, 6:10], x_ref[:, 6:10])
        e = x - x_ref
        H = np.zeros((N + 1, NX, NX))
        H[:, np.arange(NX), np.arange(NX)] = pb.state_weights
        g = pb.state_weights * e
        w_s = data.w_perception
        if np.any(w_s > 0.0):
            start = time.perf_counter()
            s, Js = perception_residual(x, data.pad_W, pb.R_BC, pb.p_BC, target=data.s_target)
            jacobian_time += time.perf_counter() - start
            H += w_s[:, None, None] * np.einsum("nki,nkj->nij", Js, Js)
            g += w_s[:, None] * np.einsum("nki,nk->ni", Js, s)
        H *= scale[:, None, None]
        g *= scale[:, None]
        Hu = scale[:N, None] * pb.input_weights
        gu = Hu * (u - data.u_ref)
        Px = np.concatenate([H[:, self._pr, self._pc].ravel(), Hu.ravel()])[self._P_perm]
        Ax = np.concatenate([self._A_ones_head, -Ad[:, self._rA, self._cA].ravel(),
                             self._A_ones_mid, -Bd[:, self._rB, self._cB].ravel(),
                             self._A_ones_tail])[self._A_perm]
        q = np.concatenate([g.ravel(), gu.ravel()])
        defect = np.concatenate([x_hat - x[0], (x_next - x[1:]).ravel()])
        lo = np.concatenate([defect, (pb.u_min - u).ravel()])
        hi = np.concatenate([defect, (pb.u_max - u).ravel()])
        return Px, Ax, q, lo, hi, jacobian_time

    # ---- iterations --------------------------------------------------------------------------

    def solve(self, x_hat, x_guess, u_guess, data: HorizonData, iterations: int) -> RtiResult:
        """K Gauss-Newton iterations from the guess; on a failed or non-finite QP the guess
        is returned unchanged with ok = False."""
        pb = self.problem
        N = pb.horizon
        x, u = np.array(x_guess, dtype=float), np.array(u_guess, dtype=float)
        times, lin_times, jac_times = [], [], []
        admm = 0
        for k in range(iterations):
            start = time.perf_counter()
            Px, Ax, q, lo, hi, jac_time = self._qp_values(x_hat, x, u, data)
            lin_times.append(time.perf_counter() - start)
            jac_times.append(jac_time)
            if not (np.all(np.isfinite(Px)) and np.all(np.isfinite(Ax)) and np.all(np.isfinite(q))
                    and np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))
                    and np.all(lo <= hi)):
                times.append(time.perf_counter() - start)
                return RtiResult(np.array(x_guess), np.array(u_guess), False, "non-finite QP data",
                                 k, admm, times, lin_times, jac_times)
            self.solver.update(Px=Px, Ax=Ax, q=q, l=lo, u=hi)
            self.solver.warm_start(x=self._zero, y=self._y)
            res = self.solver.solve(raise_error=False)
            status = res.info.status_val
            admm += int(res.info.iter)
            dz = res.x
            usable = status in _ACCEPTED or (status in _ACCEPTED_IF_FEASIBLE
                                             and res.info.prim_res <= MAX_PRIMAL_RESIDUAL)
            if not usable or dz is None or not np.all(np.isfinite(dz)):
                times.append(time.perf_counter() - start)
                # A workspace left with a bad iterate would poison the next warm start.
                self._y = np.zeros(self.n_con)
                return RtiResult(np.array(x_guess), np.array(u_guess), False,
                                 str(res.info.status), k, admm, times, lin_times, jac_times)
            self._y = np.array(res.y)
            x = x + dz[:self.n_x].reshape(N + 1, NX)
            u = u + dz[self.n_x:].reshape(N, NU)
            times.append(time.perf_counter() - start)
        return RtiResult(x, pb.clip_input(u), True, "solved", iterations, admm, times, lin_times,
                         jac_times)
