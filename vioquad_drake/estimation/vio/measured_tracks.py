"""Helpers of the stereo front end's measurement-level entry (`StereoFrontEnd.process_tracks`):
finding tracks by id and the detector's minimum distance between corners. Pure numpy."""

from __future__ import annotations

import numpy as np


def lookup(keys, queries) -> np.ndarray:
    """Index in `keys` of each of `queries` (-1: absent); keys unique."""
    keys, queries = np.asarray(keys), np.asarray(queries)
    if not len(keys):
        return np.full(len(queries), -1, np.int64)
    order = np.argsort(keys, kind="stable")
    pos = np.minimum(np.searchsorted(keys[order], queries), len(keys) - 1)
    return np.where(keys[order][pos] == queries, order[pos], -1)


def spread_out(candidates, existing, min_distance: float) -> np.ndarray:
    """Indices of the candidates (in order, strongest first) kept greedily so that none is
    within `min_distance` of an existing point or of a kept one (goodFeaturesToTrack's
    minDistance with the tracks masked out)."""
    cell = max(float(min_distance), 1e-9)
    grid: dict = {}
    for u, v in np.asarray(existing, float).reshape(-1, 2):
        grid.setdefault((int(u // cell), int(v // cell)), []).append((u, v))
    kept, r2 = [], min_distance * min_distance
    for i, (u, v) in enumerate(np.asarray(candidates, float).reshape(-1, 2)):
        gu, gv = int(u // cell), int(v // cell)
        if any((u - a) ** 2 + (v - b) ** 2 < r2 for du in (-1, 0, 1) for dv in (-1, 0, 1)
               for a, b in grid.get((gu + du, gv + dv), ())):
            continue
        kept.append(i)
        grid.setdefault((gu, gv), []).append((u, v))
    return np.array(kept, dtype=np.int64)
