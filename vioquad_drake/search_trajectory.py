"""The search trajectory (DESIGN.md "search"): a lawnmower over the search area as a min-snap
piecewise polynomial through its corners (2.7), by the same machinery as the landing plan.

Lines along x at each of `search.y_lines`, alternating direction, at `search.altitude`, from the
current position (the take-off point's hover). Velocities at the corners are free (the plan
rounds them); it starts and ends at rest. Segment times are distance / speed, with the turns
and the first and last segments (from and to rest) given more so the peak speed stays near
`search.speed` and the corners overshoot less. Yaw is held.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Optional

import numpy as np
from pydrake.trajectories import PiecewisePolynomial

from vioquad_drake.interfaces import GRAVITY, KIND_SEARCH
from vioquad_drake.min_snap import Boundary, min_snap_through
from vioquad_drake.references import PolynomialReference

K_R = 4
REST_FACTOR = 1.6      # first and last segments start or end at rest
TURN_FACTOR = 2.0      # the short cross-line segments: less overshoot of the area
MIN_SEGMENT_S = 1.0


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


def segment_durations(points, speed: float) -> np.ndarray:
    """Distance / speed; the cross-line turns get TURN_FACTOR more (measured on the default
    area: peak speed 1.23 m/s at 1 m/s, overshoot 0.3 m along x and 0.56 m along y; equal
    times overshoot 1.5 m), the segments from and to rest REST_FACTOR more."""
    steps = np.diff(points, axis=0)
    d = np.linalg.norm(steps, axis=1)
    T = np.maximum(d / speed, MIN_SEGMENT_S)
    T[np.abs(steps[:, 0]) < 1e-9 * np.maximum(d, 1.0)] *= TURN_FACTOR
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
    T = segment_durations(points, search.speed)
    breaks = float(t0) + np.concatenate([[0.0], np.cumsum(T)])
    zeros = np.zeros(3)
    layout, C = min_snap_through(
        breaks, Boundary({0: points[0], 1: zeros, 2: zeros, 3: zeros}),
        Boundary({0: points[-1], 1: zeros, 2: zeros, 3: zeros}),
        waypoints=points[1:-1].T, order=planner.order, k=K_R)
    if not np.all(np.isfinite(C)):
        return SearchPlan(None, False, "search QP gave non-finite coefficients",
                          (time.perf_counter() - wall) * 1e3, float(T.sum()), points)
    yaw_pp = PiecewisePolynomial.ZeroOrderHold([breaks[0], breaks[-1]], np.array([[yaw, yaw]]))
    reference = PolynomialReference(layout.to_piecewise_polynomial(C), yaw_pp, KIND_SEARCH,
                                    gravity=gravity)
    return SearchPlan(reference, True, f"lawnmower through {len(points)} points",
                      (time.perf_counter() - wall) * 1e3, float(T.sum()), points)
