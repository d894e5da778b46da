"""The landing QP in its reduced coordinates is a least-distance problem,

    min |z|^2  s.t.  G z <= h,

(`min_snap.ReducedBasis` whitens the min-snap cost to the identity and eliminates the
equalities), and a least-distance problem has an exact finite algorithm: Lawson and Hanson's
reduction to non-negative least squares ("Solving Least Squares Problems", ch. 23). With
E = [-G^T; -h^T] ((r+1) x R) and f = e_{r+1}, solve min |E u - f| over u >= 0 (scipy's NNLS, an
active-set method) and let q = E u - f:

- q = 0: the rows are infeasible, and u is Farkas's certificate: u >= 0, G^T u = 0, h^T u = -1
  (no z can meet the rows with u > 0 together; their families name what is infeasible);
- else z = -q[:r] / q[r] is the optimum, and lambda = -u / q[r] >= 0 are the multipliers of
  min |z|^2 / 2 (z = -G' lambda; lambda > 0 only on active rows).

Exact to rounding where ADMM stops at a tolerance: on the certified landing QPs (66 unknowns,
17-1000 rows) it matched Clarabel at 1e-8 and took 0.75 ms median, 18 ms p95, against Drake's
OSQP at 38 / 100 ms, which returned rows broken by up to 0.2 (unit rows) as "solved" and hit its
iteration limit on a third of them (docs/DECISIONS.md). A numerically ambiguous answer (neither
a point meeting the rows to FEAS_TOL nor a clean certificate) is reported as such, never as a
solution.
"""

from __future__ import annotations

import dataclasses

import numpy as np

FEAS_TOL = 1e-7     # a solution's rows hold to this (relative to 1 + max |h|)
FARKAS_TOL = 1e-7   # an infeasibility certificate's |G^T u| to this (relative to |u|)

SOLVED, INFEASIBLE, INACCURATE = "solved", "infeasible", "inaccurate"


@dataclasses.dataclass
class LeastDistance:
    z: np.ndarray | None          # the optimum (status SOLVED), else None
    status: str                   # SOLVED, INFEASIBLE or INACCURATE
    multipliers: np.ndarray       # SOLVED: lambda >= 0 per row; INFEASIBLE: Farkas's u
    violation: float              # largest G z - h of z (or of the NNLS point), inf if none


def least_distance(G, h, maxiter: int | None = None) -> LeastDistance:
    """min |z|^2 s.t. G z <= h, exactly (see the module docstring). G (R, r), h (R,)."""
    from scipy.optimize import nnls
    G = np.asarray(G, dtype=float)
    h = np.asarray(h, dtype=float)
    R, r = G.shape
    if R == 0:
        return LeastDistance(np.zeros(r), SOLVED, np.zeros(0), 0.0)
    E = np.vstack([-G.T, -h[None, :]])
    f = np.zeros(r + 1)
    f[-1] = 1.0
    try:
        u, _ = nnls(E, f, maxiter=maxiter or 10 * R)
    except RuntimeError:            # the iteration limit: no answer
        return LeastDistance(None, INACCURATE, np.zeros(R), float("inf"))
    q = E @ u - f
    feas_tol = FEAS_TOL * (1.0 + float(np.max(np.abs(h))))
    if q[-1] < -1e-12:
        z = -q[:-1] / q[-1]
        violation = float(np.max(G @ z - h))
        if violation <= feas_tol:
            return LeastDistance(z, SOLVED, -u / q[-1], violation)
    else:
        violation = float("inf")
    # Farkas: u >= 0 with G^T u = 0 and h^T u < 0 proves the rows infeasible.
    scale = max(float(np.linalg.norm(u)), 1e-300)
    if float(h @ u) < 0 and float(np.linalg.norm(G.T @ u)) <= FARKAS_TOL * scale * (
            1.0 + float(np.max(np.linalg.norm(G, axis=1)))):
        return LeastDistance(None, INFEASIBLE, u, violation)
    return LeastDistance(None, INACCURATE, u, violation)
