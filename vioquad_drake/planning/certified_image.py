"""The `certified_image` FOV method: the image rectangle itself certified in continuous time
(`pyramid_certificate`), where `certified` certifies the cone inscribed in it
(docs/FOV_CERTIFICATE.md, section 12). Per plan: the certified segments (all, or all but the
last when the body-over-pad end is below `pyramid_certificate.switch_height`); per piece of each
segment a reference thrust direction z_ref, a reference plan's mean one there, and a tilt budget
beta around it: the largest angle the reference plan's thrust takes from z_ref there plus a
slack (BETA_SLACKS, tried in turn, within [BETA_FLOOR, BETA_MAX]; the short first pieces of
segment 0 get START_SLACK only: the start fixes the thrust there). The reference plan is the
unconstrained optimum, then (if that gives no acceptable plan) the sampled method's. Each set of
rows, with planner.max_climb as rows (`fov_certificate.climb_rows`), goes through
`certified_fov.attempt` (the QP, the float64 acceptance); after the first set, the first
segment's rows are built and solved alone first (`_attempt`). An accepted plan's references are
refined from it (`refine`). A start outside its own rows at the smallest budget is refused at
once.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from vioquad_drake.planning import fov_certificate as fc
from vioquad_drake.planning import pyramid_certificate as pc
from vioquad_drake.planning.certified_fov import (CertifiedResult, RecheckedRows, attempt,
                                                 max_climb_rows, refusal)

BETA_FLOOR = 0.02      # rad: smallest tilt budget of a piece
BETA_MAX = 0.45        # rad: the image shrinks by the budget: more is hardly ever certified
# Budget above the reference plan's own spread, tried in turn: the unconstrained plan's
# references with each of BETA_SLACKS, a further reference's with the first only. With the
# climb as rows, on four grids of 500 starts (bench/planner.py, seeds 15-17, and 15 with the
# fx = fy = 554 camera) a slack of 0.08, or a further reference with more than 0.01, certified
# none of the 2000 starts the others had not.
BETA_SLACKS = (0.01, 0.03)
FIRST_PIECE_S = 0.1    # s: pieces of segment 0 shorter than this get START_SLACK only
START_SLACK = 0.01
REFINE_ROUNDS = 3      # the references re-taken from the accepted plan at most this often
REFINE_GAIN = 0.02     # while the cost falls by this fraction


@dataclasses.dataclass(frozen=True)
class ImageCertificate(RecheckedRows):
    """The image certificate's budgets, references and geometry (see RecheckedRows)."""
    beta: tuple                 # per segment: the tilt budget of each piece
    z_ref: tuple                # per segment: each piece's reference thrust direction (P, 3)
    yaw_coeffs: np.ndarray
    geometry: pc.PyramidGeometry

    def rows(self, pad_at_break, segments=None) -> fc.CertificateRows:
        return pc.pyramid_rows(self.layout, self.segments if segments is None else segments,
                               self.beta, self.yaw_coeffs, self.geometry, pad_at_break,
                               self.pad_velocity, self.thrust, self.gravity, K=self.K,
                               pieces=self.pieces, z_ref=self.z_ref)


def tilt_budgets(prob, C0, segments, slack: float) -> tuple:
    """(beta, z_ref) per segment, per piece: the unconstrained plan's mean thrust direction
    there, and the largest angle of its thrust from it plus `slack`, within [BETA_FLOOR,
    BETA_MAX]; the short first pieces START_SLACK only (the thrust can hardly change there, and
    every radian of budget shrinks the image the start sees)."""
    pieces = int(prob.config.fov_subdivisions)
    betas, zs = [], []
    for k in range(prob.layout.segments):
        ends = fc.piece_breaks(pieces, k == 0)
        if k not in segments:     # no rows: placeholders only
            betas.append(np.full(len(ends) - 1, BETA_FLOOR))
            zs.append(np.tile(pc.VERTICAL, (len(ends) - 1, 1)))
            continue
        z, spread = pc.thrust_directions(prob.layout, C0, k, ends, prob.gravity)
        beta = np.clip(spread + slack, BETA_FLOOR, BETA_MAX)
        if k == 0:
            first = np.diff(ends) * prob.layout.durations[0] < FIRST_PIECE_S
            beta[first] = np.clip(spread[first] + START_SLACK, START_SLACK, BETA_MAX)
        betas.append(beta)
        zs.append(z)
    return tuple(betas), tuple(zs)


def _attempt(prob, C0, solve, cert, pads_at_break, climb, first_alone: bool,
             shortcut: bool = False, guide=None):
    """`attempt` on the certificate's rows and the climb rows -> (Attempt, rows). With
    `first_alone`, the first certified segment's rows are built and solved on their own
    first: when they are infeasible the rest is never built (rows that cannot hold on their
    own cannot hold with the others; most refused references end there). `shortcut` and
    `guide` as in `attempt`."""
    segs, join = cert.segments, fc.CertificateRows.join
    if first_alone and len(segs) > 1:
        in_head = climb.rows.seg == segs[0]
        head = join(cert.rows(pads_at_break, segs[:1]), climb.where(in_head))
        pre = attempt(prob, C0, solve, head, shortcut=False)
        if pre.start_family or pre.C is None and "nfeasible" in pre.message:
            return dataclasses.replace(pre, message=pre.message.replace(
                "QP infeasible", "QP infeasible (the first segment's rows alone)", 1),
                first_segment=True), head
        rows = join(head, cert.rows(pads_at_break, segs[1:]), climb.where(~in_head))
    else:
        rows = join(cert.rows(pads_at_break), climb)
    return attempt(prob, C0, solve, rows, shortcut=shortcut, guide=guide), rows


def refine(prob, C0, solve, tried, cert, certified, slack, pads_at_break, climb):
    """The references (z_ref, beta) taken again from the accepted plan, which tilts where the
    unconstrained one did not, and the QP solved again, while its cost (|z|^2 of the reduced
    coordinates: the snap cost above the unconstrained one's) falls by REFINE_GAIN; every
    plan kept is itself certified. -> (attempt, certificate, rounds kept)."""
    cost, rounds = float(solve.last_z @ solve.last_z), 0
    for _ in range(REFINE_ROUNDS):
        beta, z_ref = tilt_budgets(prob, tried.C, certified, slack)
        cand = dataclasses.replace(cert, beta=beta, z_ref=z_ref)
        again, _ = _attempt(prob, C0, solve, cand, pads_at_break, climb, first_alone=False,
                            guide=tried.C)
        if again.C is None:
            break
        new_cost = float(solve.last_z @ solve.last_z)
        if new_cost > (1.0 - REFINE_GAIN) * cost:
            if new_cost < cost:
                tried, cert, rounds = again, cand, rounds + 1
            break
        tried, cert, cost, rounds = again, cand, new_cost, rounds + 1
    return tried, cert, rounds


def certified_image_plan(prob, C0, solve, geometry: pc.PyramidGeometry, thrust, end_height,
                         more_references=None, acceptable=None) -> CertifiedResult:
    """-> CertifiedResult. `prob` the landing planner's problem, `C0` the unconstrained optimum,
    `solve` its solver, `thrust` (tau_min, tau_max), `end_height` the body's end height above
    the pad. The references (z_ref, beta) come from C0 first, then from each plan
    `more_references()` yields (tried only when C0's fail: e.g. the sampled method's plan,
    which tilts the camera toward the pad where the unconstrained one tilts it away); a
    certified plan for which `acceptable(C)` is False (e.g. one climbing more than allowed)
    is passed over for the next reference. The rows, not the reference, decide: every plan
    returned is certified."""
    cfg, L, g = prob.config, prob.layout, prob.gravity
    K, pieces = int(cfg.fov_normals), int(cfg.fov_subdivisions)
    m = L.segments
    h_switch = pc.switch_height(geometry, BETA_FLOOR)
    end_ok = end_height >= h_switch
    certified = tuple(range(m if end_ok else m - 1))
    if not certified:
        return CertifiedResult(None, "certified_image: one segment ends over the pad below the "
                               f"switch height {h_switch:.2f} m, nothing left to certify",
                               family=fc.SIGHT)
    t_switch = float(L.breaks[len(certified)])
    where = "to the end" if end_ok else f"to t_switch = t0 + {t_switch - prob.t0:.2f} s"
    a0 = L.evaluate(C0, [prob.t0], 2)[0]
    if a0[2] + g < thrust[0] or np.linalg.norm(a0 + [0, 0, g]) > thrust[1]:
        return CertifiedResult(None, "certified_image: infeasible start (thrust): |a0 + g| "
                               f"outside [{thrust[0]:.2f}, {thrust[1]:.2f}] m/s^2",
                               family=fc.THRUST)
    pads_at_break = prob.pads(L.breaks[:-1])
    acceptable = acceptable or (lambda C: (True, ""))
    last_fail, rows = "", None
    climb = max_climb_rows(prob, C0, end_height)      # as the cone has them

    def references():
        yield "the unconstrained plan", C0
        for name, C in (more_references() if more_references else ()):
            yield name, C

    for r, (ref_name, ref) in enumerate(references()):
        for i, slack in enumerate(BETA_SLACKS if r == 0 else BETA_SLACKS[:1]):
            beta, z_ref = tilt_budgets(prob, ref, certified, slack)
            cert = ImageCertificate(layout=L, C=C0, segments=certified,
                                    pad_velocity=prob.pad_velocity, thrust=tuple(thrust),
                                    gravity=g, K=K, pieces=pieces, t0=prob.t0, beta=beta,
                                    z_ref=z_ref, yaw_coeffs=prob.yaw_coeffs, geometry=geometry)
            first = r == 0 and i == 0
            tried, rows = _attempt(prob, C0, solve, cert, pads_at_break, climb,
                                   first_alone=not first, shortcut=first)
            if tried.start_family:
                if first:
                    fam = tried.start_family
                    return CertifiedResult(None, f"certified_image: infeasible start ({fam}): "
                                           f"the start state breaks its own {fam} rows",
                                           family=fam)
                break     # a larger budget shrinks the image at the start too: no use trying
            if tried.C is None:
                last_fail = tried.message
                continue
            how = tried.message + ("" if tried.unconstrained else
                                   f" (references from {ref_name}, tilt slack {slack})")
            if not tried.unconstrained:
                tried, cert, rounds = refine(prob, C0, solve, tried, cert, certified, slack,
                                             pads_at_break, climb)
                how += f", refined {rounds}x" if rounds else ""
            ok, why = acceptable(tried.C)
            if not ok:    # a larger budget leaves more room to tilt instead of climbing
                last_fail = f"{how}: {why}"
                continue
            return CertifiedResult(tried.C, f"certified_image {where}: {how}", t_switch,
                                   margin=tried.margin,
                                   certificate=dataclasses.replace(cert, C=tried.C))
    return refusal(rows, C0, prob, last_fail, "certified_image")
