"""The continuous-time FOV certificate: rows linear in the position coefficients whose
satisfaction proves that the pad centre (and a disc of `keep_radius` around it) projects inside
the down image for every t of the certified interval. The argument is in docs/FOV_CERTIFICATE.md;
in short, per segment k with budgets beta_k, gamma_k (beta_k + gamma_k + kappa <= alpha_min):

  (T)  n_j . a_xy - c_K tan(beta_k) (a_z + g) <= 0           tilt of z_B <= beta_k
  (F)  tau_min <= a_z + g <= tau_max cos(beta_k)              thrust within the envelope
  (L)  n_j . (l - r)_xy + c_K M_k - c_K tan(gamma_k) (r_z - l_z + p_z - d_k - e) <= 0
                                                              line of sight <= gamma_k

for K world-fixed horizontal unit normals n_j (c_K = cos(pi / K)), with every polynomial row
imposed on all its Bernstein coefficients over `pieces` equal subintervals of the segment (the
first segment's first piece halved further, `piece_breaks`); the convex-hull property: a
polynomial on an interval lies below its largest Bernstein coefficient there.
M_k = |p_BC,xy| + d_k + e + keep_radius and d_k = 2 sin(beta_k / 2) |p_BC| bound the camera
offset R_WB p_BC for any yaw and any tilt <= beta_k, e the assumed tracking and pad error.
"""

from __future__ import annotations

import dataclasses
import functools
from math import comb, cos, pi

import numpy as np

from vioquad_drake.planning.min_snap import LocalRows, PiecewiseLayout

TILT, THRUST, SIGHT, CLIMB = "tilt", "thrust", "line of sight", "climb"


def piece_breaks(pieces: int, first: bool = False) -> tuple:
    """Subinterval ends in [0, 1]: `pieces` equal ones; the first segment's first piece is
    also halved down to 1/32, because the start fixes the first three coefficients (position,
    velocity, acceleration) and with them the first three Bernstein coefficients: a start
    moving outwards would otherwise put a control point outside on a wide first piece."""
    ends = set(np.round(np.arange(pieces + 1) / pieces, 12))
    if first:
        ends |= {1.0 / pieces / 2 ** i for i in range(1, 6)}
    return tuple(sorted(ends))


def bernstein_matrix(degree: int, pieces=1) -> np.ndarray:
    """(P (degree+1), degree+1): monomial coefficients of a polynomial in s on [0, 1] to
    its Bernstein coefficients on each of P subintervals: `pieces` equal ones, or between the
    given ends (de Casteljau subdivision, done exactly as a change of variable). Read-only:
    cached, every plan asks for the same few."""
    ends = piece_breaks(pieces) if isinstance(pieces, int) else tuple(float(e) for e in pieces)
    return _bernstein(int(degree), ends)


@functools.lru_cache(maxsize=64)
def _bernstein(n: int, ends: tuple) -> np.ndarray:
    to_bern = np.array([[comb(k, i) / comb(n, i) if i <= k else 0.0 for i in range(n + 1)]
                        for k in range(n + 1)])
    blocks = []
    for a, b in zip(ends[:-1], ends[1:]):
        w = b - a
        # q(u) = p(a + w u): coefficient of u^j is sum_i c_i C(i, j) a^(i-j) w^j
        S = np.array([[comb(i, j) * a ** (i - j) * w ** j if j <= i else 0.0
                       for i in range(n + 1)] for j in range(n + 1)])
        blocks.append(to_bern @ S)
    out = np.vstack(blocks)
    out.flags.writeable = False
    return out


def derivative_matrix(order: int, p: int) -> np.ndarray:
    """(order+1-p, order+1): monomial coefficients of d^p/ds^p."""
    D = np.zeros((order + 1 - p, order + 1))
    for j in range(order + 1 - p):
        D[j, j + p] = np.prod(np.arange(j + 1, j + p + 1)) if p else 1.0
    return D


def normals(K: int) -> np.ndarray:
    """K world-fixed horizontal unit normals (K, 2); max_j n_j . v >= cos(pi / K) |v|."""
    ang = 2.0 * pi * np.arange(K) / K
    return np.stack([np.cos(ang), np.sin(ang)], axis=1)


@dataclasses.dataclass(frozen=True)
class CertificateGeometry:
    """What the rows need from the camera and the assumptions."""
    p_BC: np.ndarray          # camera position on the body, m
    kappa: float              # optical axis from -z_B, rad
    alpha: float              # smallest half-angle to the image border the plan may use, rad
    error: float              # assumed body-to-pad error per axis (tracking + estimate), m
    keep_radius: float        # disc around the pad centre kept in view, m

    def offset_bound(self, beta):
        """(M, d): horizontal bound on R_WB p_BC plus errors and radius, and the drop of its
        vertical component below p_BC,z, for tilts <= beta and any yaw."""
        norm = float(np.linalg.norm(self.p_BC))
        d = 2.0 * np.sin(np.asarray(beta) / 2.0) * norm
        return float(np.hypot(*self.p_BC[:2])) + d + self.error + self.keep_radius, d

    def depth_offset(self, d):
        """Lower bound of the camera's height above the body point's, less the vertical error."""
        return self.p_BC[2] - d - self.error


def kappa_of(R_BC) -> float:
    """Angle of the optical axis (camera z) from body -z."""
    z = np.asarray(R_BC, dtype=float)[:, 2]
    return float(np.arccos(np.clip(-z[2], -1.0, 1.0)))


@dataclasses.dataclass
class CertificateRows:
    """The rows of the certified segments, with the family of each row."""
    rows: LocalRows
    family: np.ndarray        # (R,) str

    def residual(self, C) -> np.ndarray:
        return self.rows.residual(C)

    def where(self, mask) -> "CertificateRows":
        """The rows where `mask` (R,) is True."""
        r = self.rows
        return CertificateRows(LocalRows(r.seg[mask], r.coef[mask], r.ub[mask]),
                               self.family[mask])

    @staticmethod
    def join(*parts: "CertificateRows") -> "CertificateRows":
        return CertificateRows(LocalRows.stack([p.rows for p in parts]),
                               np.concatenate([p.family for p in parts]))


class RowCollector:
    """Rows added block by block (segment, coefficients (R, 3, n+1), bounds (R,), family),
    joined into one CertificateRows at the end."""

    def __init__(self):
        self._segs, self._coefs, self._ubs, self._fams = [], [], [], []

    def add(self, seg: int, coef, ub, family: str):
        self._segs.append(np.full(len(ub), seg))
        self._coefs.append(coef)
        self._ubs.append(ub)
        self._fams.extend([family] * len(ub))

    def rows(self) -> "CertificateRows":
        if not self._segs:
            return CertificateRows(LocalRows.stack([]), np.zeros(0, dtype=object))
        return CertificateRows(LocalRows(np.concatenate(self._segs), np.concatenate(self._coefs),
                                         np.concatenate(self._ubs)),
                               np.array(self._fams, dtype=object))


def certificate_rows(layout: PiecewiseLayout, segments, beta, gamma, geometry: CertificateGeometry,
                     pad_at_break, pad_velocity, thrust, gravity: float, K: int = 8,
                     pieces: int = 2) -> CertificateRows:
    """(T), (F), (L) rows on the listed segments with budgets beta[k], gamma[k]; pad_at_break
    (m, 3) the pad centre at each segment's start, thrust = (tau_min, tau_max)."""
    n = layout.order
    N = normals(K)
    cK = cos(pi / K)
    D2 = derivative_matrix(n, 2)
    mats = {first: (bernstein_matrix(n - 2, piece_breaks(pieces, first)) @ D2,
                    bernstein_matrix(n, piece_breaks(pieces, first))) for first in (False, True)}
    tau_min, tau_max = thrust
    out = RowCollector()
    add = out.add

    for k in segments:
        Ba, Bp = mats[k == 0]           # acceleration (per T^2) and position
        lin = Bp[:, 1]                  # Bernstein coefficients of s (the column of c_1)
        Tk = layout.durations[k]
        A = Ba / Tk ** 2
        ra = len(A)
        tb, tg = np.tan(beta[k]), np.tan(gamma[k])
        # (T): n_jx a_x + n_jy a_y - cK tan(beta) a_z <= cK tan(beta) g
        coef = np.zeros((K, ra, 3, n + 1))
        coef[:, :, 0] = N[:, 0, None, None] * A[None]
        coef[:, :, 1] = N[:, 1, None, None] * A[None]
        coef[:, :, 2] = -cK * tb * A[None]
        add(k, coef.reshape(-1, 3, n + 1), np.full(K * ra, cK * tb * gravity), TILT)
        # (F): tau_min - g <= a_z <= tau_max cos(beta) - g
        coef = np.zeros((2, ra, 3, n + 1))
        coef[0, :, 2], coef[1, :, 2] = A, -A
        add(k, coef.reshape(-1, 3, n + 1),
            np.concatenate([np.full(ra, tau_max * np.cos(beta[k]) - gravity),
                            np.full(ra, gravity - tau_min)]), THRUST)
        # (L): -n.r_xy - cK tan(gamma) r_z <= -(n.l_xy + cK tan(gamma) l_z + cK M
        #                                        - cK tan(gamma) (p_z - d - e))
        M, d = geometry.offset_bound(beta[k])
        l0 = np.asarray(pad_at_break[k], dtype=float)
        lv = np.asarray(pad_velocity, dtype=float) * Tk
        lb = l0[None, :] + lin[:, None] * lv[None, :]                 # (rp, 3)
        rp = len(Bp)
        coef = np.zeros((K, rp, 3, n + 1))
        coef[:, :, 0] = -N[:, 0, None, None] * Bp[None]
        coef[:, :, 1] = -N[:, 1, None, None] * Bp[None]
        coef[:, :, 2] = -cK * tg * Bp[None]
        const = N @ lb[:, :2].T                                        # (K, rp)
        const = const + cK * tg * lb[None, :, 2] + cK * M - cK * tg * geometry.depth_offset(d)
        add(k, coef.reshape(-1, 3, n + 1), -const.reshape(-1), SIGHT)
    return out.rows()


def climb_rows(layout: PiecewiseLayout, z_max: float, pieces: int = 2) -> CertificateRows:
    """r_z(t) <= z_max on every segment: the height's Bernstein coefficients on the same pieces
    as the certificate's rows (the convex hull bounds the polynomial), family CLIMB. As rows,
    the QP finds the plan that keeps the pad in view without climbing more, where a climb
    checked after the solve could only refuse the unconstrained-in-height optimum."""
    n = layout.order
    out = RowCollector()
    for k in range(layout.segments):
        Bp = bernstein_matrix(n, piece_breaks(pieces, k == 0))
        coef = np.zeros((len(Bp), 3, n + 1))
        coef[:, 2] = Bp
        out.add(k, coef, np.full(len(Bp), float(z_max)), CLIMB)
    return out.rows()


def usage(layout: PiecewiseLayout, C, pads_fn, geometry: CertificateGeometry, gravity: float,
          samples: int = 16, K: int = 8):
    """Per segment, the largest tilt and line-of-sight angle (K-gon measure, offsets bounded as
    in the rows at zero tilt) a plan uses: (tilt (m,), sight (m,)) rad. For the split."""
    m = layout.segments
    s = np.linspace(0.0, 1.0, samples)
    times = (layout.breaks[:-1, None] + layout.durations[:, None] * s[None, :]).reshape(-1)
    pos = layout.evaluate(C, times, 0)
    acc = layout.evaluate(C, times, 2)
    N = normals(K)
    cK = cos(pi / K)
    thrust = acc[:, 2] + gravity
    tilt = np.arctan2(np.max(acc[:, :2] @ N.T, axis=1) / cK, np.maximum(thrust, 1e-6))
    M, d = geometry.offset_bound(0.0)
    w = pads_fn(times) - pos
    depth = pos[:, 2] - pads_fn(times)[:, 2] + geometry.depth_offset(d)
    sight = np.where(depth > 1e-6,
                     np.arctan2(np.max(w[:, :2] @ N.T, axis=1) / cK + M, np.maximum(depth, 1e-6)),
                     pi / 2)
    return tilt.reshape(m, samples).max(1), sight.reshape(m, samples).max(1)


def split_budgets(tilt, sight, total: float, floor: float = 0.04):
    """beta_k + gamma_k = total per segment, in proportion to the usage (tilt, sight); each at
    least what the plan uses where that fits, and at least `floor`."""
    tilt, sight = np.maximum(tilt, 1e-3), np.maximum(sight, 1e-3)
    beta = total * tilt / (tilt + sight)
    beta = np.clip(beta, floor, total - floor)
    return beta, total - beta


def end_sight_angle(geometry: CertificateGeometry, camera_depth_body: float) -> float:
    """The line-of-sight budget the rows need with the body level right above the pad centre
    at body height `camera_depth_body` above it: atan(M(0) / (h + p_z - e))."""
    M, d = geometry.offset_bound(0.0)
    depth = camera_depth_body + geometry.depth_offset(d)
    return float(np.arctan2(M, depth)) if depth > 0 else pi / 2


def switch_height(geometry: CertificateGeometry, beta_floor: float) -> float:
    """Body height above the pad below which the body-over-pad end cannot be certified: where
    the line of sight alone needs alpha - kappa - beta_floor. h_s = M / tan(alpha - kappa -
    beta_floor) - p_z + e (see docs/FOV_CERTIFICATE.md)."""
    M, d = geometry.offset_bound(beta_floor)
    room = geometry.alpha - geometry.kappa - beta_floor
    if room <= 0:
        return float("inf")
    return float(M / np.tan(room) - geometry.depth_offset(d))
