"""The FOV-constrained landing plan (4.10)-(4.16): `plan_landing(...) -> LandingPlan`.

From the current state (r0, v0, a0, yaw0) to the landing end (body above the pad at
pad z + h_r + margin, descending at v_land plus the pad's velocity, level, at the pad heading
nearest the current yaw under the pad's symmetry), n = 7, m = 8 by default, k_r = 4, k_psi = 2.
Yaw is planned first (only equality constraints: the KKT solve is its exact optimum); position
is a QP solved exactly as a least-distance problem (`planner.qp_solver: nnls`; or OSQP on a Drake
MathematicalProgram), with the FOV rows of the method:

- "none" (config.fov false): no FOV rows.
- "thesis": (4.15)-(4.16) at the knots, after the (4.8)-(4.9) check; solved once, checked.
- "certified" (the default): the rows of `fov_certificate` on Bernstein coefficients, sufficient
  for the pad in view at every t of [t0, t_switch] (`certified_fov`, docs/FOV_CERTIFICATE.md).
  A plan is accepted only if the solver converged and its rows hold in float64 with a margin
  beyond the solver's tolerance; the exact projection is then checked as a verification.
- "certified_image": the image rectangle itself, at the planned yaw, sufficient for the pad
  in the image under the assumed attitude and position errors (`certified_image`,
  `pyramid_certificate`; docs/FOV_CERTIFICATE.md, section 12). Opt-in: see its limits there.
- "sampled": cones at sample times, calibrated by the exact check (`sampled_fov`).

The half-angles come from the down camera's intrinsics less `fov_margin`
(`config.planner_config.planner_half_angles`). With a flight envelope (the bounds the
controller imposes, (4.21)) the duration covers the yaw change, the certified thrust rows use
its thrust bounds, and every plan is checked against it at DENSE_RATE_HZ: a certified plan
outside it is re-planned longer (at most MAX_LENGTHEN times), then refused.

The QP works in `min_snap.ReducedBasis` coordinates: equality constraints eliminated, the snap
cost whitened to |z|^2. Any z meets the boundary conditions and continuity exactly.

Nothing here raises on bad states or solver failures: the LandingPlan says what happened.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Optional

import numpy as np

from vioquad_drake.config.planner_config import planner_half_angles
from vioquad_drake.core.flatness import attitude_from_thrust, flat_to_state
from vioquad_drake.core.port_types import GRAVITY, KIND_LANDING
from vioquad_drake.core.references import PolynomialReference
from vioquad_drake.planning import fov_certificate as fc
from vioquad_drake.planning import pyramid_certificate as pc
from vioquad_drake.planning import fov_constraints as fov
from vioquad_drake.planning import sampled_fov
from vioquad_drake.planning.certified_fov import certified_plan
from vioquad_drake.planning.certified_image import certified_image_plan
from vioquad_drake.planning.flyability import (dense_times, envelope_check, nearest_heading,
                                               yaw_duration)
from vioquad_drake.planning.least_distance import least_distance
from vioquad_drake.planning.min_snap import QP_SOLVERS, Boundary, PiecewiseLayout, ReducedBasis
from vioquad_drake.planning.time_allocation import landing_duration

K_R, K_PSI = 4, 2
CHECK_RATE_HZ = 100.0
CERTIFIED = ("certified", "certified_image")
MAX_LENGTHEN = 3           # certified: re-plans with a longer duration when (4.21) fails
LENGTHEN = 1.35
NO_ENVELOPE_THRUST = (0.5 * GRAVITY, 1.5 * GRAVITY)  # rows of a plan asked without an envelope


@dataclasses.dataclass
class LandingPlan:
    reference: Optional[PolynomialReference]   # None unless success
    success: bool                # a plan was produced
    feasible: bool               # the start passed the feasibility check and the QP was feasible
    message: str
    build_ms: float              # matrices and MathematicalProgram
    solve_ms: float              # the QP solver's calls
    duration: float
    max_fov_violation_px: float  # pad centre outside the image border along the plan, 0 inside
    method: str                  # "certified", "certified_image", "sampled", "thesis", "none"
    t0: float = 0.0
    t_dur: float = 0.0           # the thesis's unfloored time allocation (regeneration rule)
    solves: int = 0
    max_fov_excess_rad: float = float("nan")  # largest excursion out of the alpha box, <= 0 inside
    total_ms: float = 0.0        # the whole call
    certified_until: float = float("nan")     # certified: the end of the certified interval
    refused_family: str = ""     # a refusal: "tilt", "thrust", "line of sight", "envelope", ...
    envelope: object = None      # flyability.EnvelopeCheck of the plan (None: no envelope)
    certificate: object = None   # certified: certified_fov.Certificate, to re-check it later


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


def _fail(method, message, t0, feasible=False, duration=0.0, t_dur=0.0, family="",
          **kw) -> LandingPlan:
    return LandingPlan(reference=None, success=False, feasible=feasible, message=message,
                       build_ms=kw.get("build_ms", 0.0), solve_ms=kw.get("solve_ms", 0.0),
                       duration=duration, max_fov_violation_px=float("nan"), method=method,
                       t0=t0, t_dur=t_dur, solves=kw.get("solves", 0),
                       total_ms=kw.get("total_ms", 0.0), refused_family=family)


def plan_landing(t0, r0, v0, a0, yaw0, pad_position, pad_yaw, pad_velocity, config, camera,
                 rest_height, duration=None, yaw_rate0: float = 0.0, gravity: float = GRAVITY,
                 envelope=None, heading_symmetry: int = 1) -> LandingPlan:
    """One landing plan (see the module docstring). `pad_position` is the pad centre at t0,
    `pad_velocity` its constant velocity; `config` a PlannerConfig; `camera` the down camera's
    CameraModel; `rest_height` h_r; `duration` overrides the time allocation; `envelope` the
    FlightEnvelope shared with the controller (None: thrust and rates are not checked, and the
    message says so); `heading_symmetry` the pad's rotational symmetry order."""
    wall = time.perf_counter()
    method = config.fov_method if config.fov else "none"
    spent = dict(build_ms=0.0, solve_ms=0.0, solves=0)
    T = duration
    try:
        for attempt in range(MAX_LENGTHEN + 1):
            plan = _plan(float(t0), r0, v0, a0, float(yaw0), pad_position, float(pad_yaw),
                         pad_velocity, config, camera, float(rest_height), T, float(yaw_rate0),
                         gravity, method, envelope, int(heading_symmetry))
            for key in spent:
                spent[key] += getattr(plan, key)
            if not (method in CERTIFIED and plan.success and plan.envelope is not None
                    and not plan.envelope.ok):
                break
            if attempt == MAX_LENGTHEN or duration is not None:
                plan = _fail(method, "no plan within the flight envelope (4.21) after "
                             f"{attempt + 1} duration(s), the last {plan.duration:.2f} s: "
                             f"{plan.envelope.worst()} over its bound", float(t0), feasible=True,
                             duration=plan.duration, t_dur=plan.t_dur, family="envelope")
                break
            T = plan.duration * LENGTHEN      # the allocation is a lower bound: try longer
    except Exception as e:  # noqa: BLE001 - reported in the plan, never raised in the loop
        plan = _fail(method, f"planner error: {type(e).__name__}: {e}", float(t0))
    plan.build_ms, plan.solve_ms, plan.solves = (spent["build_ms"], spent["solve_ms"],
                                                 spent["solves"])
    plan.total_ms = (time.perf_counter() - wall) * 1e3
    return plan


class _Solver:
    """The landing QP's solver (`planner.qp_solver`) over the reduced coordinates, with the
    time it takes; `tolerance` what its solutions' unit rows may be off by, `last` its newest
    answer's multipliers or infeasibility certificate (nnls; None for osqp)."""

    def __init__(self, basis: ReducedBasis, name: str = "nnls"):
        self.basis, self.name, self.qp = basis, name, None
        self.tolerance = QP_SOLVERS[name].tolerance
        self.build_ms = self.solve_ms = 0.0
        self.solves = 0
        self.unconverged = 0

    @property
    def last(self):
        return None if self.qp is None else self.qp.last

    def __call__(self, rows):
        """(C or None, status) over LocalRows."""
        t = time.perf_counter()
        G, h = self.basis.reduce(rows)
        self.build_ms += (time.perf_counter() - t) * 1e3
        C, status, converged = self.reduced(G, h)
        if C is not None:
            self.unconverged += not converged
        return C, status

    def reduced(self, G, h):
        """(C or None, status, converged) over rows already in reduced coordinates."""
        if self.qp is None:       # built at the first QP: most plans need none
            self.qp = QP_SOLVERS[self.name](self.basis.reduced_size)
            self.build_ms += self.qp.build_ms
        res = self.qp.solve(G, h)
        self.build_ms += res.build_ms
        self.solve_ms += res.solve_ms
        self.solves += 1
        self.last_z = res.z
        if res.z is None:
            return None, res.status, False
        return self.basis.coefficients(res.z), res.status, bool(res.converged)


def _sampled_reference(prob, C0, check_times, solve, alpha_min, yaw_end, thrust, camera):
    """The sampled method's plan as a reference for the image certificate (yields (name, C)).
    Only a reference: its solves' convergence is not the plan's (the rows decide), so an
    unconverged one of them does not count against the certified plan."""
    if not fov.is_down_looking(camera.R_BC):
        return
    unconverged = solve.unconverged
    C, _ = sampled_fov.sampled_plan(prob, C0, check_times, solve, alpha_min, yaw_end, thrust)
    solve.unconverged = unconverged
    if C is not None:
        yield "the sampled plan", C


def _climb(pos, r0, end_pad, end_height) -> float:
    """How far positions `pos` (N, 3) rise above the higher of the start and the end."""
    return float(np.max(pos[:, 2]) - max(r0[2], end_pad[2] + end_height))


def _climb_ok(layout, C, times, r0, end_pad, end_height, max_climb):
    climb = _climb(layout.evaluate(C, times, 0), r0, end_pad, end_height)
    return climb <= max_climb, f"it climbs {climb:.2f} m (> planner.max_climb {max_climb} m)"


def certificate_geometry(config, camera) -> fc.CertificateGeometry:
    """The certificate's camera and assumptions for a config whose alphas are resolved."""
    return fc.CertificateGeometry(
        p_BC=np.asarray(camera.p_BC, dtype=float), kappa=fc.kappa_of(camera.R_BC),
        alpha=min(config.alpha_x, config.alpha_y), error=config.fov_position_margin,
        keep_radius=config.fov_keep_radius)


def image_geometry(config, camera) -> pc.PyramidGeometry:
    """The image certificate's camera and assumptions for a config whose alphas are resolved:
    the rectangle the alphas give back with `fov_margin` (the camera's own by default, an
    explicit alpha's narrower one), the tracked attitude within `fov_margin` of the plan's."""
    return pc.PyramidGeometry(
        R_BC=np.asarray(camera.R_BC, dtype=float), p_BC=np.asarray(camera.p_BC, dtype=float),
        half_width=float(np.tan(config.alpha_y + config.fov_margin)),
        half_height=float(np.tan(config.alpha_x + config.fov_margin)),
        attitude_margin=config.fov_margin, error=config.fov_position_margin,
        keep_radius=config.fov_keep_radius)


def _plan(t0, r0, v0, a0, yaw0, pad_position, pad_yaw, pad_velocity, config, camera,
          rest_height, duration, yaw_rate0, gravity, method, envelope, symmetry) -> LandingPlan:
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
    alpha_x, alpha_y = planner_half_angles(config, camera.intrinsics)
    config = dataclasses.replace(config, alpha_x=alpha_x, alpha_y=alpha_y)

    # Start attitude and camera point, from the start acceleration and yaw.
    R0 = flat_to_state(r0, v0, a0, np.zeros(3), [yaw0], [0.0], gravity=gravity).R[0]
    c0 = r0 + R0 @ camera.p_BC
    depth0 = c0[2] - pad0[2]
    end_height = rest_height + config.end_height_margin
    lateral = float(np.hypot(*(pad0[:2] - r0[:2])))
    yaw_end = nearest_heading(yaw0, pad_yaw, symmetry)
    alloc = landing_duration(depth0, lateral, v0, config)
    T = alloc.duration
    if envelope is not None:
        T = max(T, yaw_duration(yaw_end - yaw0, yaw_rate0, envelope.omega_z_max))
    T = float(duration) if duration is not None else T
    fail = dict(duration=T, t_dur=alloc.t_dur)
    if depth0 <= 0:
        return _fail(method, f"camera is not above the pad (depth {depth0:.3f} m)", t0, **fail)

    alpha_min = min(alpha_x, alpha_y)
    if method == "thesis":
        theta0 = fov.thesis_angles(c0, pad0)
        if not fov.thesis_feasible(theta0, alpha_x, alpha_y):
            return _fail(method, "infeasible start (4.8)-(4.9): |theta(t0)| = "
                         f"({abs(theta0[0]):.3f}, {abs(theta0[1]):.3f}) rad >= alpha", t0,
                         family="line of sight", **fail)
    elif method in ("sampled",) + CERTIFIED:
        if not fov.is_down_looking(camera.R_BC) and method == "sampled":
            return _fail(method, "the sampled FOV method needs a down-looking camera", t0, **fail)
        if method == "sampled" and config.fov_calibrate:
            start_excess = fov.check_plan(camera, [t0], pad0[None], r0[None], R0[None],
                                          alpha_x, alpha_y).box_excess[0]
            if not start_excess < -sampled_fov.BUDGET_MARGIN:
                where = ("outside the alpha box by" if start_excess >= 0
                         else "inside the alpha box by only")
                return _fail(method, f"infeasible start: the pad is {where} "
                             f"{abs(start_excess):.3f} rad (needs > {sampled_fov.BUDGET_MARGIN} "
                             "inside)", t0, family="line of sight", **fail)
        elif method == "sampled":
            e1, e2 = fov.level_camera_axes([yaw0], camera.R_BC)
            theta, phi = fov.demands(e1, e2, a0[None], c0[None], pad0[None], gravity)
            if theta[0] + phi[0] >= alpha_min - sampled_fov.BUDGET_MARGIN:
                return _fail(method, "infeasible start: pad angle + tilt (1-norm) = "
                             f"{theta[0]:.3f} + {phi[0]:.3f} rad >= alpha {alpha_min:.3f}", t0,
                             family="line of sight", **fail)

    # Boundary conditions (4.11)-(4.12): start state, the landing end.
    layout = PiecewiseLayout(t0 + np.linspace(0.0, T, config.segments + 1), config.order)
    end_pad = pad0 + v_pad * T
    end = Boundary({0: end_pad + [0.0, 0.0, end_height], 1: v_pad + [0.0, 0.0, -config.v_land],
                    2: np.zeros(3), 3: np.zeros(3)})
    start = Boundary({0: r0, 1: v0, 2: a0})
    yaw_c = ReducedBasis(layout, K_PSI, Boundary({0: [yaw0], 1: [yaw_rate0]}),
                         Boundary({0: [yaw_end], 1: [0.0], 2: [0.0]}), dims=1).coefficients()
    basis = ReducedBasis(layout, K_R, start, end, dims=3)
    prob = _Problem(layout=layout, basis=basis, yaw_coeffs=yaw_c, t0=t0, T=T, pad0=pad0,
                    pad_velocity=v_pad, camera=camera, config=config, gravity=gravity)
    solve = _Solver(basis, config.qp_solver)
    build_ms = (time.perf_counter() - build) * 1e3

    def timing():
        return dict(build_ms=build_ms + solve.build_ms, solve_ms=solve.solve_ms,
                    solves=solve.solves)

    thrust = ((envelope.tau_min, envelope.tau_max) if envelope is not None
              else NO_ENVELOPE_THRUST)
    check_times = t0 + np.linspace(0.0, T, max(int(np.ceil(T * CHECK_RATE_HZ)) + 1, 101))
    C = basis.coefficients()          # the unconstrained optimum (4.10)-(4.14)
    message = "unconstrained (FOV constraints off)"
    certified_until, certificate = float("nan"), None
    if method == "thesis":
        theta_end = fov.thesis_angles(end_pad + [0.0, 0.0, end_height]
                                      + sampled_fov.level_offset(camera, yaw_end), end_pad)
        rows = fov.thesis_rows(layout, fov.thesis_angles(c0, pad0), theta_end,
                               alpha_x, alpha_y, gravity)
        if len(rows) and np.max(rows.residual(C)) <= 0:
            # The unconstrained optimum meets every row: it is the QP's optimum.
            message = "thesis constraints (4.15)-(4.16) at the knots: inactive at the optimum"
        else:
            C, status = solve(rows)
            if C is None:
                return _fail(method, f"thesis FOV QP infeasible ({status})", t0, **fail,
                             **timing())
            message = "thesis constraints (4.15)-(4.16) at the knots: active"
    elif method == "sampled":
        C, message = sampled_fov.sampled_plan(prob, C, check_times, solve, alpha_min, yaw_end,
                                              thrust)
        if C is None:
            return _fail(method, message, t0, **fail, **timing())
    elif method in CERTIFIED:
        if method == "certified":
            res = certified_plan(prob, C, solve, certificate_geometry(config, camera), thrust,
                                 end_height)
        else:
            res = certified_image_plan(
                prob, C, solve, image_geometry(config, camera), thrust, end_height,
                more_references=lambda: _sampled_reference(prob, C, check_times, solve,
                                                           alpha_min, yaw_end, thrust, camera),
                acceptable=lambda Cc: _climb_ok(layout, Cc, check_times, r0, end_pad,
                                                end_height, config.max_climb))
        if res.C is None:
            return _fail(method, res.message, t0, family=res.family, **fail, **timing())
        C, message, certified_until = res.C, res.message, res.certified_until
        certificate = res.certificate
    if solve.unconverged:
        if method != "thesis" and method != "none":
            return _fail(method, f"the QP solver ({solve.name}) did not converge: not flown "
                         f"({message})", t0, family="solver", **fail, **timing())
        message += f" ({solve.unconverged} {solve.name} solve(s) did not converge)"

    check = prob.check(C, check_times)
    checked, pos, _ = check
    if method == "sampled" and np.max(sampled_fov.excess(prob, C, check_times, yaw_end,
                                                         check)) > 0:
        # The exact check is what the sampled method rests on: a plan that loses the pad is
        # not a plan.
        return _fail(method, f"no plan keeps the pad in view ({message})", t0,
                     family="line of sight", **fail, **timing())
    climb = _climb(pos, r0, end_pad, end_height)
    if climb > config.max_climb:
        return _fail(method, f"the plan climbs {climb:.2f} m (> planner.max_climb "
                     f"{config.max_climb} m): recentre instead ({message})", t0,
                     family="climb", **fail, **timing())
    flight = None
    if envelope is not None:
        flight = envelope_check(layout, C, yaw_c, envelope, gravity, dense_times(t0, T))
        message += ("; (4.21) held at {} times".format(flight.samples) if flight.ok
                    else f"; (4.21) not held: {flight.worst()}")
    else:
        message += "; thrust and rates not checked (no flight envelope)"
    reference = PolynomialReference(layout.to_piecewise_polynomial(C),
                                    layout.to_piecewise_polynomial(yaw_c), KIND_LANDING,
                                    v_land=config.v_land, pad_velocity=v_pad, gravity=gravity)
    return LandingPlan(reference=reference, success=True, feasible=True, message=message,
                       duration=T, max_fov_violation_px=checked.max_violation_px, method=method,
                       t0=t0, t_dur=alloc.t_dur, max_fov_excess_rad=checked.max_box_excess,
                       certified_until=certified_until, envelope=flight,
                       certificate=certificate, **timing())


def warm_up(config) -> None:
    """Factor the landing QP's structure for `config` once (the ReducedBasis cache) and load
    the exact solver (importing scipy.optimize takes 0.3-0.7 s here), so the first plan in
    the control loop costs what the others do."""
    least_distance(np.ones((1, 1)), np.ones(1))
    layout = PiecewiseLayout(np.linspace(0.0, 1.0, config.segments + 1), config.order)
    zeros = np.zeros(3)
    ReducedBasis(layout, K_PSI, Boundary({0: [0.0], 1: [0.0]}),
                 Boundary({0: [0.0], 1: [0.0], 2: [0.0]}), dims=1)
    ReducedBasis(layout, K_R, Boundary({0: zeros, 1: zeros, 2: zeros}),
                 Boundary({0: zeros, 1: zeros, 2: zeros, 3: zeros}), dims=3)


