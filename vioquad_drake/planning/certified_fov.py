"""The certified FOV method of the landing QP: budgets, rows of `fov_certificate`, the QP, and the
acceptance of a plan only when its rows hold in float64 with a margin beyond the solver's
tolerance (docs/FOV_CERTIFICATE.md).

Per plan: the certified segments (all, or all but the last when the body-over-pad end cannot be
certified, see `fov_certificate.switch_height`); the start's own tilt and line of sight (the
first Bernstein coefficient of a segment is the start value: a start outside the budget is
refused at once); the split of alpha - kappa between tilt and line of sight per segment from
what the unconstrained plan uses; then the QP over the rows and the climb rows
(`fov_certificate.climb_rows`, planner.max_climb), tightened by TIGHTEN, at most len(SPLITS) + 1
splits (one when the first segment's rows alone are infeasible). The unconstrained optimum is
the answer when it already meets the rows with the margin (it is then the QP's optimum).
"""

from __future__ import annotations

import abc
import dataclasses
from math import cos, pi

import numpy as np

from vioquad_drake.planning import fov_certificate as fc
from vioquad_drake.planning.least_distance import INFEASIBLE

# Per unit of the solver's tolerance (its `tolerance`: OSQP's eps_abs 2e-3, nnls 1e-5), in unit
# rows of the whitened coordinates: rows are imposed TIGHTEN inside and must hold in float64 by
# ACCEPT_MARGIN, more than the solver may be off by.
TIGHTEN, ACCEPT_MARGIN = 3.0, 1.25
BETA_FLOOR = 0.04      # rad: smallest tilt budget of a segment
START_ROOM = 0.01      # rad: budget left above the start's own tilt / line of sight
SPLITS = (0.3, 0.55)
GENERATION_SLACK = 0.05  # rows the unconstrained plan meets by less than this start in the QP
MAX_GENERATION_ROUNDS = 6   # further tilt shares of the budget tried after the usage-based split


@dataclasses.dataclass(frozen=True)
class RecheckedRows(abc.ABC):
    """What both certificate methods keep of an accepted plan, to re-check its rows against a
    new pad estimate (they are affine in the pad position) while it is flown: the plan, its
    certified segments and the rows' common inputs; subclasses add their own and `rows`."""
    layout: object
    C: np.ndarray
    segments: tuple
    pad_velocity: np.ndarray
    thrust: tuple
    gravity: float
    K: int
    pieces: int
    t0: float

    @abc.abstractmethod
    def rows(self, pad_at_break, segments) -> fc.CertificateRows:
        """The method's rows on `segments`, with the pad centre at each break."""

    def margin(self, pad_position, t: float) -> float:
        """Smallest margin (rows' value below their bound, scaled by their length) of the rows
        on the segments not yet over at time t, with the pad centre at `pad_position` at time
        t: > 0 the plan still certifies."""
        L = self.layout
        pad_t0 = np.asarray(pad_position, dtype=float) - self.pad_velocity * (t - self.t0)
        rest = tuple(k for k in self.segments if L.breaks[k + 1] > t)
        if not rest:
            return float("inf")
        pads = pad_t0 + np.outer(L.breaks[:-1] - self.t0, self.pad_velocity)
        rows = self.rows(pads, rest)
        norm = np.linalg.norm(rows.rows.coef.reshape(len(rows.rows.ub), -1), axis=1)
        return float(np.min(-rows.residual(self.C) / np.maximum(norm, 1e-12)))


@dataclasses.dataclass(frozen=True)
class Certificate(RecheckedRows):
    """The cone certificate's budgets and geometry (see RecheckedRows)."""
    beta: np.ndarray
    gamma: np.ndarray
    geometry: fc.CertificateGeometry

    def rows(self, pad_at_break, segments) -> fc.CertificateRows:
        return fc.certificate_rows(self.layout, segments, self.beta, self.gamma, self.geometry,
                                   pad_at_break, self.pad_velocity, self.thrust, self.gravity,
                                   K=self.K, pieces=self.pieces)


@dataclasses.dataclass
class CertifiedResult:
    C: np.ndarray | None
    message: str
    certified_until: float = float("nan")   # t_switch: the end of the certified interval
    family: str = ""                        # the refused constraint family, if refused
    margin: float = float("nan")            # smallest row margin of the accepted plan
    certificate: Certificate | None = None


def max_climb_rows(prob, C0, end_height: float) -> fc.CertificateRows:
    """planner.max_climb above the higher of the start and the end as rows
    (`fov_certificate.climb_rows`); no rows when it is unbounded."""
    cfg, L = prob.config, prob.layout
    if not np.isfinite(cfg.max_climb):
        return fc.RowCollector().rows()
    r0z = L.evaluate(C0, [prob.t0], 0)[0][2]
    z_top = max(r0z, prob.pads([L.breaks[-1]])[0][2] + end_height) + cfg.max_climb
    return fc.climb_rows(L, z_top, int(cfg.fov_subdivisions))


def _cone_angles(acc, w_xy, depth, M, gravity, K):
    """(tilt, line of sight) in the K-gon measure of the rows, at one time."""
    N = fc.normals(K)
    cK = cos(pi / K)
    thrust = acc[2] + gravity
    tilt = np.arctan2(np.max(N @ acc[:2]) / cK, thrust) if thrust > 0 else pi / 2
    sight = np.arctan2(np.max(N @ w_xy) / cK + M, depth) if depth > 0 else pi / 2
    return float(tilt), float(sight)


def certified_plan(prob, C0, solve, geometry: fc.CertificateGeometry, thrust, end_height):
    """-> CertifiedResult. `prob` the landing planner's problem, `C0` the unconstrained optimum,
    `solve` its solver, `thrust` (tau_min, tau_max), `end_height` the body's end height above
    the pad."""
    cfg, L, g = prob.config, prob.layout, prob.gravity
    K, pieces = int(cfg.fov_normals), int(cfg.fov_subdivisions)
    total = geometry.alpha - geometry.kappa
    m = L.segments
    end_ok = fc.end_sight_angle(geometry, end_height) + BETA_FLOOR <= total
    certified = list(range(m if end_ok else m - 1))
    if not certified:
        return CertifiedResult(None, "certified: one segment ends over the pad below the switch "
                               "height, nothing left to certify (use more segments)",
                               family=fc.SIGHT)
    t_switch = float(L.breaks[len(certified)])
    where = "to the end" if end_ok else f"to t_switch = t0 + {t_switch - prob.t0:.2f} s"

    # The start: its tilt and line of sight are the first coefficients of segment 0's rows.
    r0 = L.evaluate(C0, [prob.t0], 0)[0]
    a0 = L.evaluate(C0, [prob.t0], 2)[0]
    pad0 = prob.pads([prob.t0])[0]

    def start_angles(beta):
        M, d = geometry.offset_bound(beta)
        return _cone_angles(a0, (pad0 - r0)[:2], r0[2] - pad0[2] + geometry.depth_offset(d),
                            M, g, K)

    tilt0, _ = start_angles(0.0)
    _, sight0 = start_angles(tilt0)           # the offset bound at the least budget possible
    if tilt0 + sight0 > total:
        fam = fc.TILT if tilt0 > sight0 else fc.SIGHT
        return CertifiedResult(None, f"certified: infeasible start ({fam}): tilt {tilt0:.3f} + "
                               f"line of sight {sight0:.3f} rad > budget {total:.3f} rad",
                               family=fam)
    if a0[2] + g < thrust[0] or np.linalg.norm(a0 + [0, 0, g]) > thrust[1]:
        return CertifiedResult(None, "certified: infeasible start (thrust): |a0 + g| outside "
                               f"[{thrust[0]:.2f}, {thrust[1]:.2f}] m/s^2", family=fc.THRUST)

    tilt, sight = fc.usage(L, C0, prob.pads, geometry, g, K=K)
    base = fc.split_budgets(tilt, sight, total, BETA_FLOOR)
    splits = [base] + [(np.full(m, s * total), np.full(m, (1 - s) * total)) for s in SPLITS]
    pads_at_break = prob.pads(L.breaks[:-1])
    last_fail = ""
    climb = max_climb_rows(prob, C0, end_height)

    def cert(C, beta, gamma):
        return Certificate(layout=L, C=C, segments=tuple(certified),
                           pad_velocity=prob.pad_velocity, thrust=tuple(thrust), gravity=g, K=K,
                           pieces=pieces, t0=prob.t0, beta=beta, gamma=gamma,
                           geometry=geometry)

    for i, (beta, gamma) in enumerate(splits):
        beta, gamma = beta.copy(), gamma.copy()
        # Room for the start in segment 0.
        room = min(START_ROOM, (total - tilt0 - sight0) / 2)
        for _ in range(3):    # the offset bound grows with beta: settle beta_0 against it
            beta[0] = np.clip(beta[0], tilt0 + room, total - start_angles(beta[0])[1] - room)
        beta[0] = max(beta[0], tilt0)
        gamma[0] = total - beta[0]
        rows = fc.CertificateRows.join(
            fc.certificate_rows(L, certified, beta, gamma, geometry, pads_at_break,
                                prob.pad_velocity, thrust, g, K=K, pieces=pieces), climb)
        tried = attempt(prob, C0, solve, rows, shortcut=i == 0)
        if tried.start_family:
            fam = tried.start_family
            return CertifiedResult(None, f"certified: infeasible start ({fam}): the start "
                                   f"state breaks its own {fam} row", family=fam)
        if tried.C is not None:
            how = tried.message + ("" if tried.unconstrained else f" (split {i + 1})")
            return CertifiedResult(tried.C, f"certified {where}: {how}", t_switch,
                                   margin=tried.margin, certificate=cert(tried.C, beta, gamma))
        last_fail = tried.message
        if tried.first_segment:
            # Another split of the same total budget rescued 1 of 2000 such starts (planner
            # grids of seeds 15-17 and a narrow camera) and cost a refusal 10 ms each.
            break
    return refusal(rows, C0, prob, last_fail)


@dataclasses.dataclass
class Attempt:
    """One set of certificate rows tried: the accepted coefficients, or why not."""
    C: np.ndarray | None
    message: str = ""
    margin: float = float("nan")
    unconstrained: bool = False   # C is the unconstrained optimum (no QP)
    start_family: str = ""        # a row on the start's own values broken: its family
    first_segment: bool = False   # the first segment's rows alone are infeasible


def attempt(prob, C0, solve, rows, shortcut: bool = True, guide=None) -> Attempt:
    """The QP over `rows` (fc.CertificateRows), accepted only if its rows hold in float64 by
    ACCEPT_MARGIN. Rows on the start's own values (fixed by the boundary conditions, no free
    coefficient in them) are exact: they must hold, with no margin for a solver. With
    `shortcut`, the unconstrained optimum C0 is the answer when it meets every row. `guide`
    (coefficients, default C0): the rows it breaks or nearly meets start the constraint
    generation; a guide other than C0 (a plan near the answer) also skips the first segment's
    separate solve, which only shortens refusals."""
    G, h, scale = prob.basis.reduce(rows.rows, return_scale=True)
    fixed = np.sqrt(np.einsum("ij,ij->i", G, G)) * scale < 1e-9 * np.max(scale)
    res0 = rows.residual(C0)
    if np.any(res0[fixed] > 1e-9):
        return Attempt(None, start_family=rows.family[fixed][int(np.argmax(res0[fixed]))])
    G, h, scale_q = G[~fixed], h[~fixed], scale[~fixed]
    accept = ACCEPT_MARGIN * solve.tolerance
    if shortcut:
        margin0 = float(np.min(-res0[~fixed] / scale_q))
        if margin0 >= accept:
            return Attempt(C0, f"the unconstrained plan meets every row (margin {margin0:.4f})",
                           margin0, unconstrained=True)
    seg = rows.rows.seg[~fixed]
    first = seg == seg.min()
    res_guide = (res0 if guide is None else rows.residual(guide))[~fixed] / scale_q
    if guide is not None:
        first = np.zeros_like(first)
    C, status, converged, rows_in, first_only = _generate(
        solve, G, h - TIGHTEN * solve.tolerance, res_guide, first)
    if C is None:
        return Attempt(None, f"QP {status}{farkas_families(solve, rows.family[~fixed][rows_in])}",
                       first_segment=first_only)
    if not converged:
        return Attempt(None, f"the QP solver ({solve.name}) did not converge ({status})")
    res = rows.residual(C) / scale
    res[fixed] = np.where(rows.residual(C)[fixed] <= 1e-9, -np.inf, np.inf)
    margin = float(np.min(-res))
    if margin >= accept:
        return Attempt(C, f"every row holds by >= {margin:.2e}", margin)
    worst = rows.family[int(np.argmax(res))]
    return Attempt(None, f"a {worst} row holds only by {margin:.2e} < {accept:.2e}")


def farkas_families(solve, families) -> str:
    """': infeasible together: <families>' from the solver's infeasibility certificate (the
    rows with a positive Farkas multiplier cannot hold together), '' without one."""
    last = solve.last
    if last is None or last.status != INFEASIBLE or not len(last.multipliers):
        return ""
    u = last.multipliers
    named = sorted(set(families[u > 1e-9 * float(np.max(u))]))
    return f": infeasible together, the {' and '.join(named)} rows"


def refusal(rows, C0, prob, last_fail: str, method: str = "certified") -> CertifiedResult:
    """The refusal after every attempt failed, naming the family that binds: the rows the
    unconstrained plan breaks most, scaled like the QP's."""
    _, _, scale = prob.basis.reduce(rows.rows, return_scale=True)
    res0 = rows.residual(C0) / scale
    fams = sorted({f for f, r in zip(rows.family, res0) if r > 0})
    fam = rows.family[int(np.argmax(res0))] if len(res0) else ""
    return CertifiedResult(None, f"{method}: no plan ({last_fail}); the unconstrained plan "
                           f"breaks the {', '.join(fams) or 'no'} rows, most the {fam} rows",
                           family=fam)


def _generate(solve, G, h, res_guide, first):
    """min |z|^2 s.t. G z <= h by constraint generation: the solver gets the rows the guide
    breaks or nearly meets, then every row a solution breaks (beyond the solver's tolerance),
    until none does; the solution is then the optimum over all rows. The rows of the first
    segment (mask `first`) are solved on their own before: a start that cannot be certified
    is refused there (rows infeasible on their own are infeasible with the rest), on a
    fraction of the rows; on the planner grid's first 250 starts that decided 23 of 24
    infeasible QPs, in 4 ms where the whole set took 12-47 ms. (C or None, status, converged,
    the rows in the last QP (mask), whether the first segment's rows alone decided.)"""
    mask = res_guide > -GENERATION_SLACK
    if np.any(first) and not np.all(first):
        C, status, converged = solve.reduced(G[first], h[first])
        if C is None and "nfeasible" in status:     # nnls "infeasible", OSQP "kInfeasible..."
            return C, f"{status} (the first segment's rows alone)", converged, first, True
        if C is not None and converged:
            # Its binding rows and the rows its solution breaks start the rounds.
            near = G @ solve.last_z - h
            mask |= (near > solve.tolerance) | (first & (near > -GENERATION_SLACK))
    status, converged, C = "", False, None
    for _ in range(MAX_GENERATION_ROUNDS):
        if not np.any(mask):
            mask[np.argmax(res_guide)] = True
        C, status, converged = solve.reduced(G[mask], h[mask])
        if C is None or not converged:
            return C, status, converged, mask, False
        z = solve.last_z
        violated = (G @ z - h > solve.tolerance) & ~mask
        if not np.any(violated):
            return C, status, converged, mask, False
        mask |= violated
    return C, status + " (rows still being added at the round limit)", False, mask, False
