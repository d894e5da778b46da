"""Field-of-view constraints for the landing QP: the thesis's (4.15)-(4.16), the convex inner
approximation ("guaranteed"), and the exact projection check along a plan.

All rows act on the position coefficients C (3, m, n+1) of a `min_snap.PiecewiseLayout` and are
returned as `min_snap.LocalRows` (each row touches one segment).

thesis: |a_x(t_j)| <= tan(alpha_x - |theta_x(t_j)|) (a_z + g), and the same in y, at the m - 1
  interior knots, theta linear in j from theta(t_0) to theta(t_m) (section 4.1), in world x, y
  (as printed: no yaw), alpha_x with x because image up is body forward.

guaranteed: at dense sample times, in the level camera's horizontal axes e1, e2 (camera x, y
  rotated by the planned yaw),
    |e1.a| + |e2.a| <= tan(beta) (a_z + g)                  (tilt of the optical axis <= beta)
    |e1.(l - c)| + |e2.(l - c)| <= tan(gamma) (c_z - l_z)   (pad direction within gamma of vertical)
  with c = r + R_WB p_BC the camera point and beta + gamma <= min(alpha_x, alpha_y). The 1-norm
  bounds the 2-norm, so the optical axis is within beta of vertical and the pad within gamma of
  vertical: the pad is within beta + gamma of the optical axis, inside the cone inscribed in the
  alpha box. The only approximations left are R_WB p_BC, taken from the previous iterate, and
  the gaps between samples; `check_plan` measures both and the planner tightens where they bite.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from vioquad_drake.planning.min_snap import LocalRows, PiecewiseLayout

_SIGNS = np.array([[1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]])
_Z = np.array([0.0, 0.0, 1.0])


def is_down_looking(R_BC, tol: float = 1e-6) -> bool:
    """True when the optical axis is body -z (camera x, y horizontal on a level body)."""
    return bool(np.allclose(np.asarray(R_BC)[:, 2], [0.0, 0.0, -1.0], atol=tol))


def level_camera_axes(yaw, R_BC):
    """Camera x and y axes in W for a level body at `yaw` (N,): e1, e2 (N, 3)."""
    yaw = np.atleast_1d(np.asarray(yaw, dtype=float))
    c, s = np.cos(yaw), np.sin(yaw)
    Rz = np.zeros((len(yaw), 3, 3))
    Rz[:, 0, 0], Rz[:, 0, 1], Rz[:, 1, 0], Rz[:, 1, 1], Rz[:, 2, 2] = c, -s, s, c, 1.0
    R_BC = np.asarray(R_BC, dtype=float)
    return Rz @ R_BC[:, 0], Rz @ R_BC[:, 1]


# ---- the exact check -------------------------------------------------------------------------

@dataclasses.dataclass
class FovCheck:
    """The pad centre's projection along a plan, from the flown attitude (flatness)."""
    times: np.ndarray
    uv: np.ndarray                 # (N, 2) pixels, NaN behind the camera
    depth: np.ndarray              # (N,)
    border_px: np.ndarray          # (N,) distance outside the image border, 0 inside
    box_excess: np.ndarray         # (N,) rad: max over axes of atan|x/z| - alpha, <= 0 inside

    @property
    def max_violation_px(self) -> float:
        return float(np.max(self.border_px)) if len(self.border_px) else 0.0

    @property
    def max_box_excess(self) -> float:
        return float(np.max(self.box_excess)) if len(self.box_excess) else -np.inf


def check_plan(camera, times, pad_positions, r_WB, R_WB, alpha_x: float, alpha_y: float) -> FovCheck:
    """Project the pad centre (N, 3) from body poses (N, 3), (N, 3, 3) with `camera`."""
    p_C = camera.points_in_camera(pad_positions, r_WB, R_WB)
    uv, depth = camera.project_camera_points(p_C)
    intr = camera.intrinsics
    with np.errstate(invalid="ignore"):
        outside = np.maximum.reduce([
            -0.5 - uv[:, 0], uv[:, 0] - (intr.width - 0.5),
            -0.5 - uv[:, 1], uv[:, 1] - (intr.height - 0.5), np.zeros(len(depth))])
        ahead = depth > 0
        # alpha_y spans the image width (camera x), alpha_x its height (camera y).
        zs = np.where(ahead, depth, np.nan)
        excess = np.maximum(np.arctan(np.abs(p_C[:, 0] / zs)) - alpha_y,
                            np.arctan(np.abs(p_C[:, 1] / zs)) - alpha_x)
    border = np.where(ahead, outside, np.inf)
    return FovCheck(times=np.asarray(times, dtype=float), uv=uv, depth=depth, border_px=border,
                    box_excess=np.where(ahead, excess, np.inf))


# ---- thesis method ---------------------------------------------------------------------------

def thesis_angles(camera_point, pad) -> np.ndarray:
    """(theta_x, theta_y) = atan((l - c)_xy / (c_z - l_z)) in world axes (section 4.1)."""
    d = np.asarray(pad, dtype=float) - np.asarray(camera_point, dtype=float)
    return np.arctan2(d[:2], -d[2])


def thesis_feasible(theta0, alpha_x: float, alpha_y: float) -> bool:
    """(4.8)-(4.9): alpha - |theta(t_0)| > 0 on both axes."""
    return bool(alpha_x - abs(theta0[0]) > 0 and alpha_y - abs(theta0[1]) > 0)


def thesis_rows(layout: PiecewiseLayout, theta0, theta_end, alpha_x: float, alpha_y: float,
                gravity: float) -> LocalRows:
    """(4.15)-(4.16) at the interior knots t_1..t_m-1 with the linear theta schedule."""
    m = layout.segments
    if m < 2:
        return LocalRows.stack([])
    j = np.arange(1, m)
    theta = (np.asarray(theta0)[None, :]
             + (np.asarray(theta_end) - np.asarray(theta0))[None, :] * (j / m)[:, None])
    tan_b = np.tan(np.array([alpha_x, alpha_y])[None, :] - np.abs(theta))      # (m-1, 2)
    seg, B = layout.local_basis(layout.breaks[1:-1], 2)
    parts = []
    for axis in (0, 1):
        for sign in (1.0, -1.0):
            # sign a_axis - tan a_z <= tan g
            coef = np.zeros((m - 1, 3, layout.n_coef))
            coef[:, axis] = sign * B
            coef[:, 2] = -tan_b[:, axis:axis + 1] * B
            parts.append(LocalRows(seg, coef, tan_b[:, axis] * gravity))
    return LocalRows.stack(parts)


# ---- guaranteed method -----------------------------------------------------------------------

def demands(e1, e2, acc, camera_point, pad, gravity: float):
    """The 1-norm angles a plan uses at samples: pad from vertical (theta) and tilt (phi)."""
    w = pad - camera_point
    depth = -w[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        pad_tan = (np.abs(np.sum(e1 * w, 1)) + np.abs(np.sum(e2 * w, 1))) / depth
        tilt_tan = (np.abs(np.sum(e1 * acc, 1)) + np.abs(np.sum(e2 * acc, 1))) / (acc[:, 2] + gravity)
    theta = np.where(depth > 0, np.arctan(pad_tan), np.pi / 2)
    phi = np.where(acc[:, 2] + gravity > 0, np.arctan(tilt_tan), np.pi / 2)
    return theta, phi


def split_budget(theta, phi, alpha, floor: float):
    """beta + gamma = alpha per sample, shared in proportion to what the guide plan used."""
    total = theta + phi
    share = np.where(total > 1e-9, theta / np.maximum(total, 1e-9), 0.5)
    gamma = np.clip(alpha * share, floor, np.maximum(alpha - floor, floor))
    return alpha - gamma, gamma


class GuaranteedRows:
    """Every candidate row of the guaranteed method at the samples, for a fixed split and fixed
    camera offsets: tilt and position faces of the two 1-norm balls (4 each per sample) and the
    thrust range (2 per sample). `residuals(C)` evaluates all of them from the polynomial (cheap,
    no rows built), `rows(mask)` builds the chosen ones, so the planner can pass OSQP only the
    rows that can bind (constraint generation: add what a solution violates, re-solve)."""

    TILT, POSITION, THRUST = 0, 1, 2

    def __init__(self, layout: PiecewiseLayout, times, e1, e2, offsets, pads, tan_beta,
                 tan_gamma, thrust_range, gravity: float, with_position=None):
        self.layout, self.times = layout, np.asarray(times, dtype=float)
        self.e1, self.e2, self.offsets, self.pads = e1, e2, offsets, pads
        self.tb, self.tg = np.asarray(tan_beta), np.asarray(tan_gamma)
        self.low, self.high = thrust_range          # bounds on a_z + g
        self.g = gravity
        n = len(self.times)
        self.with_position = (np.ones(n, dtype=bool) if with_position is None
                              else np.asarray(with_position, dtype=bool))
        self.seg, self.B0 = layout.local_basis(self.times, 0)
        _, self.B2 = layout.local_basis(self.times, 2)

    def shape(self):
        return (len(self.times), 10)    # 4 tilt faces, 4 position faces, 2 thrust bounds

    def residuals(self, C) -> np.ndarray:
        """(N, 10) row value minus bound, divided by the row's natural scale (thrust for tilt,
        depth for position, g for thrust): > 0 violated, in tangent units."""
        C = np.asarray(C)
        Cs = C[:, self.seg, :]                                     # (3, N, n+1)
        pos = np.einsum("ni,dni->nd", self.B0, Cs)
        acc = np.einsum("ni,dni->nd", self.B2, Cs)
        thrust = acc[:, 2] + self.g
        w = self.pads - pos - self.offsets
        depth = -w[:, 2]
        t = np.stack([np.sum(self.e1 * acc, 1), np.sum(self.e2 * acc, 1)], axis=1)
        d = np.stack([np.sum(self.e1 * w, 1), np.sum(self.e2 * w, 1)], axis=1)
        out = np.empty((len(self.times), 10))
        safe_thrust = np.maximum(np.abs(thrust), 1e-6)
        safe_depth = np.maximum(np.abs(depth), 1e-6)
        out[:, 0:4] = (t @ _SIGNS.T - self.tb[:, None] * thrust[:, None]) / safe_thrust[:, None]
        out[:, 4:8] = (d @ _SIGNS.T - self.tg[:, None] * depth[:, None]) / safe_depth[:, None]
        out[:, 4:8] = np.where(self.with_position[:, None], out[:, 4:8], -np.inf)
        out[:, 8] = (thrust - self.high) / self.g
        out[:, 9] = (self.low - thrust) / self.g
        return out

    def rows(self, mask) -> LocalRows:
        """The rows selected by mask (N, 10)."""
        parts = []
        Z = np.zeros((len(self.times), 3))
        Z[:, 2] = 1.0
        for k, (s1, s2) in enumerate(_SIGNS):
            sel = mask[:, k]
            if np.any(sel):
                # s1 e1.a + s2 e2.a - tan(beta) a_z <= tan(beta) g
                dirs = s1 * self.e1[sel] + s2 * self.e2[sel] - self.tb[sel, None] * Z[sel]
                parts.append(LocalRows(self.seg[sel], dirs[:, :, None] * self.B2[sel, None, :],
                                       self.tb[sel] * self.g))
            sel = mask[:, 4 + k] & self.with_position
            if np.any(sel):
                # s.(l - r - o) <= tan(gamma) (r_z + o_z - l_z)
                dirs = s1 * self.e1[sel] + s2 * self.e2[sel]
                tg, o, l = self.tg[sel], self.offsets[sel], self.pads[sel]
                coef = -dirs - tg[:, None] * Z[sel]
                ub = tg * (o[:, 2] - l[:, 2]) - np.sum(dirs * (l - o), axis=1)
                parts.append(LocalRows(self.seg[sel], coef[:, :, None] * self.B0[sel, None, :], ub))
        for col, sign, bound in ((8, 1.0, self.high - self.g), (9, -1.0, self.g - self.low)):
            sel = mask[:, col]
            if np.any(sel):
                coef = np.zeros((int(sel.sum()), 3, self.layout.n_coef))
                coef[:, 2] = sign * self.B2[sel]
                parts.append(LocalRows(self.seg[sel], coef, np.full(int(sel.sum()), bound)))
        return LocalRows.stack(parts)
