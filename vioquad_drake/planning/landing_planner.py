"""The FOV-constrained landing plan (4.10)-(4.16): `plan_landing(...) -> LandingPlan`.

From the current state (r0, v0, a0, yaw0) to the landing end (body above the pad at
pad z + h_r + margin, descending at v_land plus the pad's velocity, level, pad yaw), n = 7,
m = 8 by default, k_r = 4, k_psi = 2. Yaw is planned first (it has only equality constraints:
the KKT solve is its exact optimum); position is the QP on a Drake MathematicalProgram solved
by OSQP, with the FOV rows of `fov_constraints`:

- "none" (config.fov false): no FOV rows.
- "thesis": (4.15)-(4.16) at the knots, after the (4.8)-(4.9) check; solved once, checked.
- "guaranteed": a convex inner approximation. The unconstrained plan first; if its
  exact projection keeps the pad in the alpha box it is the answer (the constraints would be
  inactive). Otherwise rounds of: the 1-norm tilt and position rows of `fov_constraints` at
  `fov_samples` times, in the level camera's axes at the planned yaw, for the camera point
  c = r + R_WB p_BC (R_WB, hence the offset, from the previous iterate's attitude: the QP plans
  the body polynomial, its rows constrain the camera), the split of each sample's budget between
  tilt and position in proportion to what the previous iterate used, and a thrust range; OSQP
  gets only the rows that can bind (constraint generation: rows the guide violates or nearly
  meets, then every row a solution violates, until none is); then the exact projection along the
  whole plan (100 Hz, attitude from flatness). Where the pad leaves the alpha box, a sample is
  added there and the round repeats (at most MAX_RESOLVES more). The per-sample budget is either
  min(alpha) (`fov_calibrate: false`, the strict cone) or calibrated by the exact projection of
  the previous iterate: the cone's usage there minus the exact excess, more than min(alpha)
  where the 1-norm cone is conservative (diagonal offsets, the wider image axis), less where the
  plan failed. Either way the reported violation is the exact check of the returned plan.

The QP works in `min_snap.ReducedBasis` coordinates: equality constraints eliminated, the snap
cost whitened to |z|^2. Any z meets the boundary conditions and continuity exactly.

Nothing here raises on bad states or solver failures: the LandingPlan says what happened.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Optional

import numpy as np

from vioquad_drake.core.flatness import attitude_from_thrust, flat_to_state
from vioquad_drake.core.port_types import GRAVITY, KIND_LANDING
from vioquad_drake.core.references import PolynomialReference
from vioquad_drake.planning import fov_constraints as fov
from vioquad_drake.planning.min_snap import (Boundary, LocalRows, PiecewiseLayout, ReducedBasis,
                                             ReducedQp)
from vioquad_drake.planning.time_allocation import landing_duration

K_R, K_PSI = 4, 2
MAX_RESOLVES = 4           # tightening re-solves of the guaranteed method
MAX_GENERATION_ROUNDS = 6  # constraint-generation re-solves per QP
INITIAL_SLACK = 0.02       # tangent units: rows the guide meets by less than this start active
GENERATION_TOL = 2e-3      # tangent units: a violation that adds its row
BUDGET_FLOOR = 0.03        # rad: smallest tilt or position budget of a sample
BUDGET_MARGIN = 0.005      # rad: held back from alpha for the solver's tolerance
TIGHTEN_MARGIN = 0.01      # rad: extra tightening beyond the measured excess
CHECK_RATE_HZ = 100.0
IMPROVE_ROUNDS = 1
THRUST_RANGE = (0.5, 1.5)  # mass-normalised thrust of the guaranteed plan, in g


@dataclasses.dataclass
class LandingPlan:
    reference: Optional[PolynomialReference]   # None unless success
    success: bool                # a plan was produced
    feasible: bool               # the start passed the feasibility check and the QP was feasible
    message: str
    build_ms: float              # matrices and MathematicalProgram
    solve_ms: float              # OSQP Solve calls (Drake re-runs setup in each)
    duration: float
    max_fov_violation_px: float  # pad centre outside the image border along the plan, 0 inside
    method: str                  # "guaranteed", "thesis" or "none"
    t0: float = 0.0
    t_dur: float = 0.0           # the thesis's unfloored time allocation (regeneration rule)
    solves: int = 0
    max_fov_excess_rad: float = float("nan")  # largest excursion out of the alpha box, <= 0 inside
    total_ms: float = 0.0        # the whole call


@dataclasses.dataclass
class _Problem:
    layout: PiecewiseLayout
    basis: ReducedBasis
    yaw_coeffs: np.ndarray       # (1, m, n+1)
    t0: float
    T: float
    pad0: np.ndarray
    pad_velocity: np.ndarray
    camera: object
    config: object
    gravity: float

    def pads(self, times):
        return self.pad0 + np.outer(np.asarray(times) - self.t0, self.pad_velocity)

    def sampler(self, times):
        """Position and yaw samplers at `times`, cached per time grid (reused every round)."""
        times = np.asarray(times, dtype=float)
        key = times.tobytes()
        cache = self.__dict__.setdefault("_samplers", {})
        if key not in cache:
            cache[key] = (self.layout.sampler(times, (0, 2)), self.layout.sampler(times, (0,)))
        return cache[key]

    def pos_acc_yaw(self, C, times):
        pos_s, yaw_s = self.sampler(times)
        return pos_s(C, 0), pos_s(C, 2), yaw_s(self.yaw_coeffs, 0)[:, 0]

    def attitude(self, acc, yaw):
        thrust = acc + np.array([0.0, 0.0, self.gravity])
        z_b = thrust / np.maximum(np.linalg.norm(thrust, axis=1), 1e-9)[:, None]
        return attitude_from_thrust(z_b, yaw)[0]

    def check(self, C, times):
        pos, acc, yaw = self.pos_acc_yaw(C, times)
        R = self.attitude(acc, yaw)
        cfg = self.config
        return fov.check_plan(self.camera, times, self.pads(times), pos, R, cfg.alpha_x,
                              cfg.alpha_y), pos, R


def _fail(method, message, t0, feasible=False, duration=0.0, t_dur=0.0, **kw) -> LandingPlan:
    return LandingPlan(reference=None, success=False, feasible=feasible, message=message,
                       build_ms=kw.get("build_ms", 0.0), solve_ms=kw.get("solve_ms", 0.0),
                       duration=duration, max_fov_violation_px=float("nan"), method=method,
                       t0=t0, t_dur=t_dur, solves=kw.get("solves", 0),
                       total_ms=kw.get("total_ms", 0.0))


def plan_landing(t0, r0, v0, a0, yaw0, pad_position, pad_yaw, pad_velocity, config, camera,
                 rest_height, duration=None, yaw_rate0: float = 0.0,
                 gravity: float = GRAVITY) -> LandingPlan:
    """One landing plan (see the module docstring). `pad_position` is the pad centre at t0,
    `pad_velocity` its constant velocity; `config` a scenario.PlannerConfig; `camera` the down
    camera's CameraModel; `rest_height` h_r; `duration` overrides the time allocation."""
    wall = time.perf_counter()
    method = config.fov_method if config.fov else "none"
    try:
        plan = _plan(float(t0), r0, v0, a0, float(yaw0), pad_position, float(pad_yaw),
                     pad_velocity, config, camera, float(rest_height), duration,
                     float(yaw_rate0), gravity, method)
    except Exception as e:  # noqa: BLE001 - reported in the plan, never raised in the loop
        plan = _fail(method, f"planner error: {type(e).__name__}: {e}", float(t0))
    plan.total_ms = (time.perf_counter() - wall) * 1e3
    return plan


class _Solver:
    """OSQP over the reduced coordinates, with the time it takes."""

    def __init__(self, basis: ReducedBasis):
        self.basis, self.qp = basis, None
        self.build_ms = self.solve_ms = 0.0
        self.solves = 0
        self.unconverged = 0

    def __call__(self, rows: LocalRows):
        """(C or None, status)."""
        t = time.perf_counter()
        if self.qp is None:
            self.qp = ReducedQp(self.basis.reduced_size)
        G, h = self.basis.reduce(rows)
        self.build_ms += (time.perf_counter() - t) * 1e3
        res = self.qp.solve(G, h)
        self.build_ms += res.build_ms
        self.solve_ms += res.solve_ms
        self.solves += 1
        if res.z is None:
            return None, res.status
        self.unconverged += not res.converged
        return self.basis.coefficients(res.z), res.status


def _plan(t0, r0, v0, a0, yaw0, pad_position, pad_yaw, pad_velocity, config, camera,
          rest_height, duration, yaw_rate0, gravity, method) -> LandingPlan:
    build = time.perf_counter()
    r0, v0, a0 = (np.asarray(x, dtype=float).reshape(3) for x in (r0, v0, a0))
    pad0 = np.asarray(pad_position, dtype=float).reshape(3)
    v_pad = np.asarray(pad_velocity, dtype=float).reshape(3)
    values = np.concatenate([[t0, yaw0, pad_yaw, rest_height, yaw_rate0], r0, v0, a0, pad0, v_pad])
    if not np.all(np.isfinite(values)):
        return _fail(method, "non-finite start state, pad or time", t0)
    if duration is not None and not (np.isfinite(duration) and duration > 0):
        return _fail(method, f"duration must be > 0, got {duration}", t0)
    if a0[2] + gravity <= 0:
        return _fail(method, "start acceleration has a_z + g <= 0 (no thrust direction)", t0)

    # Start attitude and camera point, from the start acceleration and yaw.
    R0 = flat_to_state(r0, v0, a0, np.zeros(3), [yaw0], [0.0], gravity=gravity).R[0]
    c0 = r0 + R0 @ camera.p_BC
    depth0 = c0[2] - pad0[2]
    end_height = rest_height + config.end_height_margin
    lateral = float(np.hypot(*(pad0[:2] - r0[:2])))
    alloc = landing_duration(depth0, lateral, v0, config)
    T = float(duration) if duration is not None else alloc.duration
    fail = dict(duration=T, t_dur=alloc.t_dur)
    if depth0 <= 0:
        return _fail(method, f"camera is not above the pad (depth {depth0:.3f} m)", t0, **fail)

    alpha_min = min(config.alpha_x, config.alpha_y)
    if method == "thesis":
        theta0 = fov.thesis_angles(c0, pad0)
        if not fov.thesis_feasible(theta0, config.alpha_x, config.alpha_y):
            return _fail(method, "infeasible start (4.8)-(4.9): |theta(t0)| = "
                         f"({abs(theta0[0]):.3f}, {abs(theta0[1]):.3f}) rad >= alpha", t0, **fail)
    elif method == "guaranteed":
        if not fov.is_down_looking(camera.R_BC):
            return _fail(method, "guaranteed FOV method needs a down-looking camera", t0, **fail)
        if config.fov_calibrate:
            # The start must see the pad inside the alpha box (the exact form of (4.8)-(4.9),
            # with the start's tilt): the calibrated budgets start from there.
            start_excess = fov.check_plan(camera, [t0], pad0[None], r0[None], R0[None],
                                          config.alpha_x, config.alpha_y).box_excess[0]
            if not start_excess < -BUDGET_MARGIN:
                where = ("outside the alpha box by" if start_excess >= 0
                         else "inside the alpha box by only")
                return _fail(method, f"infeasible start: the pad is {where} "
                             f"{abs(start_excess):.3f} rad (needs > {BUDGET_MARGIN} inside)",
                             t0, **fail)
        else:
            e1, e2 = fov.level_camera_axes([yaw0], camera.R_BC)
            theta, phi = fov.demands(e1, e2, a0[None], c0[None], pad0[None], gravity)
            if theta[0] + phi[0] >= alpha_min - BUDGET_MARGIN:
                return _fail(method, "infeasible start: pad angle + tilt (1-norm) = "
                             f"{theta[0]:.3f} + {phi[0]:.3f} rad >= alpha {alpha_min:.3f}", t0,
                             **fail)

    # Boundary conditions (4.11)-(4.12): start state, the landing end.
    layout = PiecewiseLayout(t0 + np.linspace(0.0, T, config.segments + 1), config.order)
    end_pad = pad0 + v_pad * T
    end = Boundary({0: end_pad + [0.0, 0.0, end_height], 1: v_pad + [0.0, 0.0, -config.v_land],
                    2: np.zeros(3), 3: np.zeros(3)})
    start = Boundary({0: r0, 1: v0, 2: a0})
    yaw_end = yaw0 + float(np.arctan2(np.sin(pad_yaw - yaw0), np.cos(pad_yaw - yaw0)))
    yaw_c = ReducedBasis(layout, K_PSI, Boundary({0: [yaw0], 1: [yaw_rate0]}),
                         Boundary({0: [yaw_end], 1: [0.0], 2: [0.0]}), dims=1).coefficients()
    basis = ReducedBasis(layout, K_R, start, end, dims=3)
    prob = _Problem(layout=layout, basis=basis, yaw_coeffs=yaw_c, t0=t0, T=T, pad0=pad0,
                    pad_velocity=v_pad, camera=camera, config=config, gravity=gravity)
    solve = _Solver(basis)
    build_ms = (time.perf_counter() - build) * 1e3

    def timing():
        return dict(build_ms=build_ms + solve.build_ms, solve_ms=solve.solve_ms,
                    solves=solve.solves)

    check_times = t0 + np.linspace(0.0, T, max(int(np.ceil(T * CHECK_RATE_HZ)) + 1, 101))
    C = basis.coefficients()          # the unconstrained optimum (4.10)-(4.14)
    message = "unconstrained (FOV constraints off)"
    if method == "thesis":
        theta_end = fov.thesis_angles(end_pad + [0.0, 0.0, end_height]
                                      + _level_offset(camera, yaw_end), end_pad)
        rows = fov.thesis_rows(layout, fov.thesis_angles(c0, pad0), theta_end,
                               config.alpha_x, config.alpha_y, gravity)
        if len(rows) and np.max(rows.residual(C)) <= 0:
            # The unconstrained optimum meets every row: it is the QP's optimum.
            message = "thesis constraints (4.15)-(4.16) at the knots: inactive at the optimum"
        else:
            C, status = solve(rows)
            if C is None:
                return _fail(method, f"thesis FOV QP infeasible ({status})", t0, **fail,
                             **timing())
            message = "thesis constraints (4.15)-(4.16) at the knots: active"
    elif method == "guaranteed":
        C, message = _guaranteed(prob, C, check_times, solve, alpha_min, yaw_end)
        if C is None:
            return _fail(method, message, t0, **fail, **timing())
    if solve.unconverged:
        message += f" ({solve.unconverged} OSQP solve(s) stopped at the iteration limit)"

    check = prob.check(C, check_times)
    checked, pos, _ = check
    if method == "guaranteed" and np.max(_excess(prob, C, check_times, yaw_end, check)) > 0:
        # The exact check is the guarantee: a plan that loses the pad is not a plan.
        return _fail(method, f"no plan keeps the pad in view ({message})", t0, **fail,
                     **timing())
    climb = float(np.max(pos[:, 2]) - max(r0[2], end_pad[2] + end_height))
    if climb > config.max_climb:
        return _fail(method, f"the plan climbs {climb:.2f} m (> planner.max_climb "
                     f"{config.max_climb} m): recentre instead ({message})", t0, **fail,
                     **timing())
    reference = PolynomialReference(layout.to_piecewise_polynomial(C),
                                    layout.to_piecewise_polynomial(yaw_c), KIND_LANDING,
                                    v_land=config.v_land, pad_velocity=v_pad, gravity=gravity)
    return LandingPlan(reference=reference, success=True, feasible=True, message=message,
                       duration=T, max_fov_violation_px=checked.max_violation_px, method=method,
                       t0=t0, t_dur=alloc.t_dur, max_fov_excess_rad=checked.max_box_excess,
                       **timing())


def warm_up(config) -> None:
    """Factor the landing QP's structure for `config` once (the ReducedBasis cache), so the
    first plan in the control loop costs what the others do."""
    layout = PiecewiseLayout(np.linspace(0.0, 1.0, config.segments + 1), config.order)
    zeros = np.zeros(3)
    ReducedBasis(layout, K_PSI, Boundary({0: [0.0], 1: [0.0]}),
                 Boundary({0: [0.0], 1: [0.0], 2: [0.0]}), dims=1)
    ReducedBasis(layout, K_R, Boundary({0: zeros, 1: zeros, 2: zeros}),
                 Boundary({0: zeros, 1: zeros, 2: zeros, 3: zeros}), dims=3)


def _level_offset(camera, yaw) -> np.ndarray:
    """R_WB p_BC for a level body at `yaw`."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ camera.p_BC


def _terminal_zone(prob: _Problem, yaw_end, depth) -> np.ndarray:
    """True where the body-over-pad end (a camera offset from the body) forces the pad out of
    the alpha cone at that camera depth: no position cone can hold there."""
    e1, e2 = fov.level_camera_axes([yaw_end], prob.camera.R_BC)
    off = _level_offset(prob.camera, yaw_end)
    offset_1 = abs(e1[0] @ off) + abs(e2[0] @ off)
    alpha = min(prob.config.alpha_x, prob.config.alpha_y)
    with np.errstate(divide="ignore"):
        return np.arctan(offset_1 / np.maximum(depth, 1e-9)) > alpha - 2 * BUDGET_FLOOR


def _excess(prob: _Problem, C, check_times, yaw_end, check=None):
    """Largest-excursion data of the exact check outside the terminal zone (`check`: the
    result of prob.check(C, check_times) when the caller already has it)."""
    checked, pos, R = check if check is not None else prob.check(C, check_times)
    cam_depth = pos[:, 2] + (R @ prob.camera.p_BC)[:, 2] - prob.pads(check_times)[:, 2]
    return np.where(~_terminal_zone(prob, yaw_end, cam_depth), checked.box_excess, -np.inf)


def _guaranteed(prob: _Problem, C, check_times, solve, alpha_min, yaw_end):
    """The guaranteed method's loop; returns (C or None, message).

    Each round: camera offsets, split and per-sample budget alpha_s from the previous iterate,
    the QP by constraint generation, the exact check along the plan. The budget is alpha_min
    (strict: the rigorous inner approximation) less what earlier failures cut, or, calibrated,
    what the exact projection of the previous iterate allows: the 1-norm cone's usage there
    minus the exact excess (more than alpha_min where the cone is conservative, less where the
    plan failed). Either way, only a plan whose exact check passes is reported as in view."""
    cfg, L, g = prob.config, prob.layout, prob.gravity
    calibrate = bool(cfg.fov_calibrate)
    excess = _excess(prob, C, check_times, yaw_end)
    if np.max(excess) <= 0:
        return C, "FOV constraints inactive: the unconstrained plan keeps the pad in the alpha box"
    times = prob.t0 + prob.T * np.arange(1, cfg.fov_samples + 1) / cfg.fov_samples
    cut = np.zeros(len(times))                 # strict mode: tightening where it failed
    alpha_cap = max(cfg.alpha_x, cfg.alpha_y) - BUDGET_MARGIN
    thrust = (THRUST_RANGE[0] * g, THRUST_RANGE[1] * g)
    best, message = None, ""
    for it in range(MAX_RESOLVES + 1):
        pos, acc, yaw = prob.pos_acc_yaw(C, times)
        R = prob.attitude(acc, yaw)
        offsets = R @ prob.camera.p_BC
        pads = prob.pads(times)
        e1, e2 = fov.level_camera_axes(yaw, prob.camera.R_BC)
        theta, phi = fov.demands(e1, e2, acc, pos + offsets, pads, g)
        if calibrate:
            exact = fov.check_plan(prob.camera, times, pads, pos, R, cfg.alpha_x,
                                   cfg.alpha_y).box_excess
            used = np.minimum(theta + phi, np.pi / 2)
            alpha = np.clip(used - np.minimum(exact, np.pi / 2) - BUDGET_MARGIN,
                            2 * BUDGET_FLOOR, alpha_cap)
        else:
            alpha = np.maximum(alpha_min - BUDGET_MARGIN - cut, 2 * BUDGET_FLOOR)
        beta, gamma = fov.split_budget(theta, phi, alpha, BUDGET_FLOOR)
        keep = ~_terminal_zone(prob, yaw_end, pos[:, 2] + offsets[:, 2] - pads[:, 2])
        cand = fov.GuaranteedRows(L, times, e1, e2, offsets, pads, np.tan(beta), np.tan(gamma),
                                  thrust, g, keep)
        C_new, status = _generate(cand, C, solve)
        if C_new is None:
            if best is None:
                return None, f"guaranteed FOV QP infeasible ({status})"
            message += f"; round {it + 1} infeasible ({status}), kept the previous iterate"
            break
        C = best = C_new
        excess = _excess(prob, C, check_times, yaw_end)
        worst = float(np.max(excess))
        if worst <= 0:
            if it + 1 >= IMPROVE_ROUNDS:
                return C, f"guaranteed: pad in the alpha box after {it + 1} constrained round(s)"
            continue
        message = f"guaranteed: pad leaves the alpha box by {worst:.4f} rad after {it + 1} round(s)"
        # Where it fails: a sample at each local worst time (and, strict, smaller budgets nearby).
        bad = np.flatnonzero(excess > 0)
        new_t, new_cut = [], []
        for run in np.split(bad, np.flatnonzero(np.diff(bad) > 1) + 1):
            k = run[np.argmax(excess[run])]
            t_bad, amount = check_times[k], excess[k] + TIGHTEN_MARGIN
            near = np.abs(times - t_bad) <= prob.T / cfg.fov_samples
            cut[near] += amount
            if np.min(np.abs(times - t_bad)) > 1e-6:
                new_t.append(t_bad)
                new_cut.append(amount)
        times = np.concatenate([times, new_t])
        cut = np.concatenate([cut, new_cut])
    return best, message


def _generate(cand, C_guide, solve):
    """Solve over all candidate rows by constraint generation: start from the rows the guide
    violates or nearly meets, add every row a solution violates, re-solve. When no candidate
    is violated the solution is the optimum of the full dense QP. (C or None, status)."""
    mask = cand.residuals(C_guide) > -INITIAL_SLACK
    status = ""
    for _ in range(MAX_GENERATION_ROUNDS):
        C, status = solve(cand.rows(mask))
        if C is None:
            return None, status
        violated = (cand.residuals(C) > GENERATION_TOL) & ~mask
        if not np.any(violated):
            return C, status
        mask |= violated
    return C, status + " (rows still being added at the round limit)"
