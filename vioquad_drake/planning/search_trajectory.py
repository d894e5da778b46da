"""The search trajectory: a lawnmower over the search area as min-snap
piecewise polynomials through waypoints (2.7), by the same machinery as the landing plan.

Lines along x at each of `search.y_lines`, alternating direction, at `search.altitude`, from the
current position (the take-off point's hover). Each leg between corners is one min-snap from
rest to rest through waypoints every `WAYPOINT_SPACING` along it: with every waypoint on the
line, the optimum of the other axes is constant, so the legs are exactly straight and the
area is covered without overshoot (free corner velocities rounded the corners by 0.3-0.6 m
outside the area and bent the lines). Sub-segment times are distance / speed, the first and
last of a leg (from and to rest) REST_FACTOR longer, so the cruise speed is about
`search.speed`. The legs join at rest, so the whole is continuous to the snap. Yaw is held.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Optional

import numpy as np
from pydrake.trajectories import PiecewisePolynomial

from vioquad_drake.core.port_types import GRAVITY, KIND_SEARCH
from vioquad_drake.core.references import PolynomialReference
from vioquad_drake.planning.min_snap import Boundary, min_snap_through

K_R = 4
REST_FACTOR = 2.2      # the first and last sub-segment of a leg start or end at rest
WAYPOINT_SPACING = 0.5  # m between waypoints along a leg
MIN_SEGMENT_S = 0.3


@dataclasses.dataclass
class SearchPlan:
    reference: Optional[PolynomialReference]
    success: bool
    message: str
    build_ms: float
    duration: float
    waypoints: np.ndarray           # (K, 3), the corners flown through, start first


def lawnmower_waypoints(search, reverse: bool = False) -> np.ndarray:
    """The corners of the lawnmower (K, 3) for a scenario.SearchConfig."""
    x0, x1 = search.x_range
    points = []
    for i, y in enumerate(search.y_lines):
        xs = (x0, x1) if i % 2 == 0 else (x1, x0)
        points += [(xs[0], y, search.altitude), (xs[1], y, search.altitude)]
    points = np.asarray(points, dtype=float)
    return points[::-1].copy() if reverse else points


def leg_waypoints(a, b) -> np.ndarray:
    """a, b and the evenly spaced waypoints between them (K, 3)."""
    n = max(2, int(np.ceil(np.linalg.norm(b - a) / WAYPOINT_SPACING - 1e-9)))
    return a + (b - a) * np.linspace(0.0, 1.0, n + 1)[:, None]


def segment_durations(points, speed: float) -> np.ndarray:
    """Sub-segment times of one leg: distance / speed, REST_FACTOR more at both ends."""
    d = np.linalg.norm(np.diff(points, axis=0), axis=1)
    T = np.maximum(d / speed, MIN_SEGMENT_S)
    T[0] *= REST_FACTOR
    T[-1] *= REST_FACTOR
    return T


def plan_search(t0: float, start, search, planner, yaw: float = 0.0, reverse: bool = False,
                gravity: float = GRAVITY) -> SearchPlan:
    """The lawnmower from `start` (3,) at rest, as a PolynomialReference of kind "search".
    `search` is a scenario.SearchConfig, `planner` a scenario.PlannerConfig (for the order)."""
    wall = time.perf_counter()
    start = np.asarray(start, dtype=float).reshape(3)
    corners = lawnmower_waypoints(search, reverse)
    if not np.all(np.isfinite(start)) or not np.isfinite(yaw):
        return SearchPlan(None, False, "non-finite start or yaw", 0.0, 0.0, corners)
    # Start at the current position; skip the first corner when already there.
    points = corners if np.linalg.norm(corners[0] - start) < 0.05 else np.vstack([start, corners])
    points[0] = start
    # At rest to the snap at the corners: the legs join continuous to the k_r-th derivative.
    rest = Boundary({p: np.zeros(3) for p in range(1, K_R + 1)})
    position, t = None, float(t0)
    for a, b in zip(points[:-1], points[1:]):
        if np.linalg.norm(b - a) < 1e-6:
            continue
        leg = leg_waypoints(a, b)
        breaks = t + np.concatenate([[0.0], np.cumsum(segment_durations(leg, search.speed))])
        layout, C = min_snap_through(
            breaks, Boundary({0: leg[0], **rest.values}), Boundary({0: leg[-1], **rest.values}),
            waypoints=leg[1:-1].T if len(leg) > 2 else None, order=planner.order, k=K_R)
        if not np.all(np.isfinite(C)):
            return SearchPlan(None, False, "search QP gave non-finite coefficients",
                              (time.perf_counter() - wall) * 1e3, t - t0, points)
        piece = layout.to_piecewise_polynomial(C)
        if position is None:
            position = piece
        else:
            position.ConcatenateInTime(piece)
        t = float(breaks[-1])
    if position is None:
        return SearchPlan(None, False, "the search area is a single point", 0.0, 0.0, points)
    breaks = [float(t0), t]
    yaw_pp = PiecewisePolynomial.ZeroOrderHold([breaks[0], breaks[-1]], np.array([[yaw, yaw]]))
    reference = PolynomialReference(position, yaw_pp, KIND_SEARCH, gravity=gravity)
    return SearchPlan(reference, True, f"lawnmower through {len(points)} corners",
                      (time.perf_counter() - wall) * 1e3, t - float(t0), points)
