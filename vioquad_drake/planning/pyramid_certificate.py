"""The image rectangle certified in continuous time: rows linear in the position coefficients
whose satisfaction proves that the pad centre (and a horizontal disc of `keep_radius` around it)
projects inside the down camera's image rectangle at every t of the certified pieces, for any
attitude within `attitude_margin` of the flatness attitude and any position within `error` per
axis of the plan. The argument is in docs/FOV_CERTIFICATE.md, section 12; in short, per piece p
(a subinterval of a segment) with a reference thrust direction z_ref (tilt tau_ref from
vertical), a tilt budget beta_p around it and the planned yaw inside
[psi_ref - delta_p, psi_ref + delta_p] (the yaw polynomial's Bernstein enclosure there):

- the reference camera is the mount on the body of flatness attitude R(z_ref, psi_ref): fixed
  on the piece. The actual camera differs from it by a rotation of at most
  eps_p = delta_p / cos(tau_ref) + beta_p / cos(tau_ref + beta_p) + attitude_margin
  (`rotation_budget`: the yaw, then the thrust direction, then tracking), so each image
  face's plane moves by at most eps_p;
- (P) a line of sight w whose angle from each face plane of the reference image pyramid is at
  least eps_p is inside the actual image. With w = (a, b, d) in reference camera axes and
  (a/d, b/d) in the image box [-U, U] x [-V, V], |w| <= d + A |a| + B |b| (a convex function
  below a linear one at the box's vertices), so the face-angle condition n_s . w >= sin(eps) |w|
  follows from the linear rows (n_s - sin(eps) (o +- A c1 +- B c2)) . w >= 0 (two signs per
  face: the other two are implied by the opposite face's rows), with margins for the disc, the
  position error and the camera offset's rotation;
- (D) the camera at least `min_depth` above the pad along the reference optical axis;
- (T) the thrust a + g e3 inside the cone of half-angle beta_p around z_ref (its K-gon inner
  polygon, homogeneous: linear), (F) its magnitude within the thrust bounds.
Every row is imposed on all Bernstein coefficients of its piece (the convex-hull property).
Choosing z_ref where the plan will tilt (decelerating, turning toward the pad) is what makes
the certificate direction-aware: the reference camera already looks where the tilted one
will, and only the deviation beta_p costs image.
"""

from __future__ import annotations

import dataclasses
from math import cos, pi, sqrt

import numpy as np

from vioquad_drake.core.flatness import attitude_from_thrust
from vioquad_drake.core.rotations import cross
from vioquad_drake.planning import fov_certificate as fc
from vioquad_drake.planning.min_snap import PiecewiseLayout

DEPTH = "depth"
VERTICAL = np.array([0.0, 0.0, 1.0])


def reference_attitude(z_ref, psi_ref: float) -> np.ndarray:
    """R(z_ref, psi_ref): the flatness attitude with body z along z_ref at yaw psi_ref."""
    z = np.asarray(z_ref, dtype=float)
    return attitude_from_thrust((z / np.linalg.norm(z))[None], np.array([float(psi_ref)]))[0][0]


def cone_normals(z_ref, K: int) -> np.ndarray:
    """K unit vectors perpendicular to z_ref, evenly around it: (K, 3), or (P, K, 3) for
    z_ref (P, 3)."""
    z = np.asarray(z_ref, dtype=float)
    z = z / np.linalg.norm(z, axis=-1, keepdims=True)
    helper = np.where((np.abs(z[..., 0]) < 0.9)[..., None], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    e1 = cross(z, helper)
    e1 /= np.linalg.norm(e1, axis=-1, keepdims=True)
    e2 = cross(z, e1)
    ang = 2.0 * pi * np.arange(K) / K
    return (np.cos(ang)[:, None] * e1[..., None, :] + np.sin(ang)[:, None] * e2[..., None, :])


@dataclasses.dataclass(frozen=True)
class PyramidGeometry:
    """The camera and the assumptions the (P) rows need."""
    R_BC: np.ndarray          # camera axes in the body (x: image u, y: image v, z: optical)
    p_BC: np.ndarray          # camera position on the body, m
    half_width: float         # U = tan: the image's half-width in normalised coordinates (u)
    half_height: float        # V (v)
    attitude_margin: float    # tracked attitude within this angle of the flatness one, rad
    error: float              # position error per axis (tracking + pad estimate), m
    keep_radius: float        # horizontal disc around the pad centre kept in view, m
    min_depth: float = 0.02   # the camera this far above the pad along the optical axis, m

    def slopes(self):
        """(A, B): |w| <= d + A |a| + B |b| for a/d in [-U, U], b/d in [-V, V]."""
        U, V = self.half_width, self.half_height
        return (sqrt(1 + U * U) - 1) / U, (sqrt(1 + V * V) - 1) / V

    def rotation_budget(self, beta, delta, tau_ref=0.0) -> np.ndarray:
        """eps: the largest rotation of the actual camera from the reference one, for a yaw
        within delta of psi_ref and a thrust direction within beta of z_ref (tilt tau_ref):
        along the flatness map the body turns by at most |d psi| / cos(tilt) for a yaw change
        and |d z| / cos(tilt) for a change of thrust direction (docs, section 12), so a path
        through (z_ref, psi) gives this bound; then the tracking error."""
        beta, tau = np.asarray(beta, dtype=float), np.asarray(tau_ref, dtype=float)
        if np.any(tau + beta >= pi / 2):
            raise ValueError("tilt budget reaches the horizontal")
        return (np.asarray(delta) / np.cos(tau) + beta / np.cos(tau + beta)
                + self.attitude_margin)

    @property
    def axial(self) -> bool:
        """The optical axis along the body's z axis (no mount tilt): a turn about body z is
        then a turn about the optical axis, which `face_rows` can take exactly."""
        return abs(abs(float(np.asarray(self.R_BC)[2, 2])) - 1.0) < 1e-9

    def face_rows(self, psi_ref: float, eps: float, z_ref=VERTICAL, spin: float = 0.0):
        """(L (R, 3), margin (R,)): rows L w >= margin on the nominal line of sight
        w = l - r - R_ref p_BC, and (o (3,), depth margin) of the (D) row, for the reference
        attitude R_ref = R(z_ref, psi_ref), a rotation of the camera by at most eps and, with
        an axial mount, a turn about the optical axis by at most `spin` on top (the yaw).

        The region kept: with w = (a, b, d) in reference camera axes and s = sin(spin), the
        cone a +- s b <= U d, -a +- s b <= U d, b +- s a <= V d, -b +- s a <= V d; every turn of
        a point of it about the optical axis by |gamma| <= spin stays in the image box
        (a cos(gamma) - b sin(gamma) <= a + s |b| for a >= 0, and <= s |b| <= U d for a < 0).
        With spin = 0 it is the image's own pyramid (4 faces)."""
        L, margin, o, q, depth = self.face_rows_many(
            np.array([psi_ref], dtype=float), np.array([eps], dtype=float),
            np.asarray(z_ref, dtype=float).reshape(1, 3), np.array([spin], dtype=float),
            turns=spin > 0)
        return L[0], margin[0], o[0], q[0], float(depth[0])

    def face_rows_many(self, psi_ref, eps, z_ref, spin, turns: bool):
        """`face_rows` for P pieces at once: psi_ref, eps, spin (P,), z_ref (P, 3) ->
        L (P, R, 3), margin (P, R), o (P, 3), q (P, 3), depth margin (P,); R = 16 with
        `turns` (the 8 faces of the turned region), else 8 (spin must then be 0)."""
        Rz = attitude_from_thrust(z_ref / np.linalg.norm(z_ref, axis=1, keepdims=True),
                                  psi_ref)[0]                                # (P, 3, 3)
        C = Rz @ np.asarray(self.R_BC, dtype=float)
        c1, c2, o = C[:, :, 0], C[:, :, 1], C[:, :, 2]                       # (P, 3)
        U, V = self.half_width, self.half_height
        A, B = self.slopes()
        sp = np.sin(spin)[:, None]
        faces = []      # (inward unit normal, its own axis's term of the |w| bound, the other's)
        for t in ((sp, -sp) if turns else (0.0 * sp,)):
            nu, nv = np.sqrt(1 + U * U + t * t), np.sqrt(1 + V * V + t * t)
            faces += [((U * o - c1 - t * c2) / nu, A * c1, B * c2),
                      ((U * o + c1 - t * c2) / nu, -A * c1, B * c2),
                      ((V * o - c2 - t * c1) / nv, B * c2, A * c1),
                      ((V * o + c2 - t * c1) / nv, -B * c2, A * c1)]
        se = np.sin(eps)[:, None]
        # Per face, |w| <= d + A |a| + B |b| with the sign of its own axis toward it only: on
        # the other side of the centre the opposite face's row is the stronger (for a < 0,
        # n_right . w >= n_left . w), so two rows (+- the other axis) per face suffice.
        L = np.stack([n - se * (o + own + sign * other)
                      for n, own, other in faces for sign in (1.0, -1.0)], axis=1)
        chord = 2.0 * np.sin((eps + spin) / 2.0) * float(np.linalg.norm(self.p_BC))  # (P,)
        # What the nominal line of sight may be off by: a point of the disc, the position
        # error (a box), the offset p_BC rotated by the camera's rotation from the reference.
        margin = (np.hypot(L[..., 0], L[..., 1]) * self.keep_radius
                  + np.abs(L).sum(axis=2) * self.error
                  + np.linalg.norm(L, axis=2) * chord[:, None])
        depth_margin = (self.min_depth + np.hypot(o[:, 0], o[:, 1]) * self.keep_radius
                        + np.abs(o).sum(axis=1) * self.error + chord)
        return L, margin, o, Rz @ np.asarray(self.p_BC, dtype=float), depth_margin


def yaw_enclosure(layout: PiecewiseLayout, yaw_coeffs, k: int, ends) -> tuple:
    """(psi_ref (P,), delta (P,)) on the pieces of segment k between `ends`: the middle and the
    half-width of the yaw polynomial's Bernstein enclosure on each piece."""
    n = layout.order
    Bm = fc.bernstein_matrix(n, ends).reshape(len(ends) - 1, n + 1, n + 1)
    b = np.einsum("pij,j->pi", Bm, np.asarray(yaw_coeffs)[0, k])
    lo, hi = b.min(axis=1), b.max(axis=1)
    return (lo + hi) / 2.0, (hi - lo) / 2.0


def pyramid_rows(layout: PiecewiseLayout, segments, beta, yaw_coeffs, geometry: PyramidGeometry,
                 pad_at_break, pad_velocity, thrust, gravity: float, K: int = 8,
                 pieces: int = 2, z_ref=None) -> fc.CertificateRows:
    """(T), (F), (P), (D) rows on the listed segments; beta[k] (P_k,) the tilt budget of each
    piece of segment k (fc.piece_breaks(pieces, k == 0)) around z_ref[k] (P_k, 3) (None:
    vertical), yaw_coeffs (1, m, n+1) the planned yaw, pad_at_break (m, 3) the pad centre at
    each segment's start, thrust (tau_min, tau_max)."""
    n = layout.order
    cK = cos(pi / K)
    D2 = fc.derivative_matrix(n, 2)
    tau_min, tau_max = thrust
    out = fc.RowCollector()
    add = out.add

    prep = {}
    for k in segments:
        ends = fc.piece_breaks(pieces, k == 0)
        P = len(ends) - 1
        Tk = layout.durations[k]
        psi_ref, delta = yaw_enclosure(layout, yaw_coeffs, k, ends)
        b_k = np.broadcast_to(np.asarray(beta[k], dtype=float), (P,))
        zr = (np.tile(VERTICAL, (P, 1)) if z_ref is None
              else np.broadcast_to(np.asarray(z_ref[k], dtype=float).reshape(-1, 3), (P, 3)))
        zr = zr / np.linalg.norm(zr, axis=1, keepdims=True)
        tau = np.arctan2(np.hypot(zr[:, 0], zr[:, 1]), zr[:, 2])     # tilt of each z_ref
        if geometry.axial:      # the yaw as a turn about the optical axis, exactly
            eps = geometry.rotation_budget(b_k, 0.0, tau)
            spin = np.asarray(delta) / np.cos(tau)
        else:
            eps, spin = geometry.rotation_budget(b_k, delta, tau), np.zeros(P)
        prep[k] = dict(ends=ends, beta=b_k, z=zr, psi=np.asarray(psi_ref, dtype=float),
                       eps=np.asarray(eps, dtype=float), spin=np.asarray(spin, dtype=float))
    # The face rows of every piece in one call per kind of region (turned or not).
    faces = {}
    for turns in (False, True):
        ks = [k for k in segments if bool(np.any(prep[k]["spin"] > 0)) == turns]
        if not ks:
            continue
        parts = geometry.face_rows_many(*(np.concatenate([prep[k][key] for k in ks])
                                          for key in ("psi", "eps", "z", "spin")), turns=turns)
        at = np.cumsum([0] + [len(prep[k]["beta"]) for k in ks])
        for j, k in enumerate(ks):
            faces[k] = tuple(x[at[j]:at[j + 1]] for x in parts)

    for k in segments:
        ends, b_k, zr = prep[k]["ends"], prep[k]["beta"], prep[k]["z"]
        P = len(ends) - 1
        Tk = layout.durations[k]
        Ba = (fc.bernstein_matrix(n - 2, ends) @ D2 / Tk ** 2).reshape(P, n - 1, n + 1)
        Bp = fc.bernstein_matrix(n, ends).reshape(P, n + 1, n + 1)
        l0 = np.asarray(pad_at_break[k], dtype=float)
        lv = np.asarray(pad_velocity, dtype=float) * Tk
        L_all, margin_all, o_all, q_all, depth_all = faces[k]
        # Every piece at once: (piece, row, Bernstein coefficient, axis, monomial).
        ra, rp = Ba.shape[1], Bp.shape[1]
        tb = np.tan(b_k)
        # (T): m_j . (a + g e3) <= cK tan(beta) z_ref . (a + g e3), m_j around z_ref
        W = cone_normals(zr, K) - (cK * tb)[:, None, None] * zr[:, None, :]   # (P, K, 3)
        coef = W[:, :, None, :, None] * Ba[:, None, :, None, :]             # (P, K, ra, 3, n+1)
        add(k, coef.reshape(-1, 3, n + 1),
            np.repeat(-gravity * W[:, :, 2].reshape(-1), ra), fc.TILT)
        # (F): tau_min <= z_ref . (a + g e3) <= tau_max cos(beta)
        za = zr[:, None, :, None] * Ba[:, :, None, :]                       # (P, ra, 3, n+1)
        ub_hi = np.repeat(tau_max * np.cos(b_k) - gravity * zr[:, 2], ra)
        ub_lo = np.repeat(gravity * zr[:, 2] - tau_min, ra)
        add(k, np.concatenate([za, -za]).reshape(-1, 3, n + 1),
            np.concatenate([ub_hi, ub_lo]), fc.THRUST)
        # (P): L (l - r - q) >= margin  <=>  L r <= L l - L q - margin, per Bernstein
        # coefficient of the piece (l is linear in s: its coefficients are l0 + b_s lv).
        pads = l0 + Bp[:, :, 1, None] * lv                                   # (P, rp, 3)
        coef = L_all[:, :, None, :, None] * Bp[:, None, :, None, :]         # (P, R, rp, 3, n+1)
        ub = (np.einsum("pjc,prc->prj", pads, L_all)
              - np.einsum("prc,pc->pr", L_all, q_all)[:, :, None] - margin_all[:, :, None])
        add(k, coef.reshape(-1, 3, n + 1), ub.reshape(-1), fc.SIGHT)
        # (D): o . (l - r - q) >= depth_margin
        coef = o_all[:, None, :, None] * Bp[:, :, None, :]                  # (P, rp, 3, n+1)
        ub = (np.einsum("pjc,pc->pj", pads, o_all)
              - np.einsum("pc,pc->p", o_all, q_all)[:, None] - depth_all[:, None])
        add(k, coef.reshape(-1, 3, n + 1), ub.reshape(-1), DEPTH)
    return out.rows()


def thrust_directions(layout: PiecewiseLayout, C, k: int, ends, gravity: float,
                      samples: int = 12) -> tuple:
    """(z_ref (P, 3), spread (P,)) of the plan C on each piece of segment k: the mean unit
    thrust direction and the largest angle of the sampled ones from it."""
    ends = np.asarray(ends, dtype=float)
    s = ends[:-1, None] + np.diff(ends)[:, None] * np.linspace(0.0, 1.0, samples)[None, :]
    t = layout.breaks[k] + layout.durations[k] * s.reshape(-1)
    A = layout.evaluate(C, t, 2) + [0.0, 0.0, gravity]
    u = (A / np.maximum(np.linalg.norm(A, axis=1, keepdims=True), 1e-9)).reshape(-1, samples, 3)
    z = u.mean(axis=1)
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    spread = np.arccos(np.clip(np.einsum("psi,pi->ps", u, z), -1.0, 1.0)).max(axis=1)
    return z, spread


def switch_height(geometry: PyramidGeometry, beta_floor: float) -> float:
    """Body height above the pad below which the end pose (level, right above the pad centre)
    cannot be certified: with the body h above the pad, w = -(h e3) - R_z p_BC, and every
    (P) and (D) row L . w >= margin is linear in h, so
    h_switch = max over rows of (margin + L . R_z p_BC) / (-L_z) (the yaw turns L and R_z p_BC
    together: it does not matter), at tilt beta_floor, no yaw change, the geometry's margins."""
    eps = float(geometry.rotation_budget(beta_floor, 0.0))
    L, margin, o, q, depth_margin = geometry.face_rows(0.0, eps)
    rows = np.vstack([L, o[None]])
    margins = np.concatenate([margin, [depth_margin]])
    down = -rows[:, 2]
    if np.any(down <= 1e-9):
        return float("inf")
    return float(np.max((margins + rows @ q) / down))
