"""The certified planner's constraint generation against one solve over every row: on the row
sets of real certified plans (the planner grid's starts, some feasible, some not) the rows
solved in rounds, with the first segment's rows on their own first, give the optimum of the
whole set, and a refusal from the first segment's rows alone is a refusal of the whole set (a
subset of rows that cannot hold together cannot hold with the others)."""

import dataclasses

import numpy as np
import pytest

from vioquad_drake.bench.planner import PAD, grid_starts
from vioquad_drake.config.planner_config import camera_half_angles, flight_envelope
from vioquad_drake.config.scenario import Scenario
from vioquad_drake.core.camera_model import CameraModel
from vioquad_drake.planning import certified_fov as cf
from vioquad_drake.planning.landing_planner import _Solver, plan_landing
from vioquad_drake.planning.least_distance import INFEASIBLE, SOLVED, least_distance

# Grid starts (seed 15) whose certified QP is infeasible (the first three) or solved by the QP.
STARTS = (56, 25, 486, 456, 439, 61)


@pytest.fixture(scope="module")
def row_sets():
    sc = Scenario()
    cam = CameraModel.from_camera_config(sc.sensors.down_camera)
    starts = grid_starts(500, 15, camera_half_angles(cam.intrinsics))
    cfg = dataclasses.replace(sc.planner, fov=True, fov_method="certified")
    seen, original = [], cf.attempt

    def recording(prob, C0, solve, rows, shortcut=True):
        seen.append((prob, rows))
        return original(prob, C0, solve, rows, shortcut)
    cf.attempt = recording
    try:
        for i in STARTS:
            r0, v0, yaw0, pad_yaw = starts[i]
            plan_landing(0.0, r0, v0, np.zeros(3), yaw0, PAD, pad_yaw, np.zeros(3), cfg, cam,
                         0.1, envelope=flight_envelope(sc.controller.pampc, 18.67),
                         heading_symmetry=1)
    finally:
        cf.attempt = original
    return seen


def test_generation_meets_one_solve_over_every_row(row_sets):
    outcomes = set()
    for prob, rows in row_sets:
        G, h, scale = prob.basis.reduce(rows.rows, return_scale=True)
        free = np.sqrt(np.einsum("ij,ij->i", G, G)) * scale >= 1e-9 * np.max(scale)
        seg = rows.rows.seg[free]
        G, h = G[free], h[free] - 3e-5
        whole = least_distance(G, h)
        solve = _Solver(prob.basis, "nnls")
        guide = G @ np.zeros(G.shape[1]) - h
        first = seg == seg.min()
        C, status, converged, _, first_decided = cf._generate(solve, G, h, guide, first)
        outcomes.add((whole.status, first_decided))
        if whole.status == SOLVED:
            assert C is not None and converged, status
            np.testing.assert_allclose(solve.last_z, whole.z, atol=1e-6)
            assert np.max(G @ solve.last_z - h) <= 1e-6
        else:
            assert whole.status == INFEASIBLE
            assert C is None, status
            if first_decided:
                assert "first segment" in status
    # Both kinds occurred, and some refusal was decided on the first segment's rows alone.
    assert (SOLVED, False) in outcomes and (INFEASIBLE, True) in outcomes, outcomes


def test_generation_guided_by_a_nearby_plan_meets_one_solve_too(row_sets):
    """A refinement starts the rounds from the rows a nearby plan (here the optimum moved by
    noise) breaks or nearly meets, without the first segment's separate solve: still the
    optimum of the whole set."""
    rng = np.random.default_rng(3)
    solved = 0
    for prob, rows in row_sets:
        G, h, scale = prob.basis.reduce(rows.rows, return_scale=True)
        free = np.sqrt(np.einsum("ij,ij->i", G, G)) * scale >= 1e-9 * np.max(scale)
        G, h = G[free], h[free] - 3e-5
        whole = least_distance(G, h)
        if whole.status != SOLVED:
            continue
        near = whole.z + 0.05 * np.linalg.norm(whole.z) * rng.normal(size=whole.z.shape) / (
            np.sqrt(len(whole.z)))
        solve = _Solver(prob.basis, "nnls")
        C, status, converged, _, first_decided = cf._generate(
            solve, G, h, G @ near - h, np.zeros(len(h), dtype=bool))
        assert C is not None and converged and not first_decided, status
        np.testing.assert_allclose(solve.last_z, whole.z, atol=1e-6)
        solved += 1
    assert solved >= 2
