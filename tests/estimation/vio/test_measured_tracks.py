"""The front end's measurement-level entry (`StereoFrontEnd.process_tracks`) against exact
geometry: points projected into the rectified pair with known depth. The given tracks pass the
image path's gates (border, grid quota, minimum distance, depth range), a track that jumps is
rejected by the same RANSAC and never taken back, and the helpers agree with brute force."""

import numpy as np
import pytest

from vioquad_drake.core.measurements import StereoFeatures
from vioquad_drake.estimation.vio.measured_tracks import lookup, spread_out
from vioquad_drake.estimation.vio.stereo_front_end import FrontEndParams, StereoFrontEnd

from tests.vio_synthetic import scenario_stereo


def scene(n=600, seed=0, far=None):
    """Points in the left camera frame L at t = 0: depths 2-12 m across the view (`far`: so
    many more beyond the front end's max depth)."""
    _, baseline, rig = scenario_stereo()
    rng = np.random.default_rng(seed)
    uv = np.column_stack([rng.uniform(0, rig.width - 1, n), rng.uniform(0, rig.height - 1, n)])
    z = rng.uniform(2.0, 12.0, n)
    if far:
        z[:far] = rng.uniform(60.0, 80.0, far)
    p_L = np.column_stack([(uv[:, 0] - rig.cx) / rig.fx * z, (uv[:, 1] - rig.cy) / rig.fy * z, z])
    return rig, p_L


def features(rig, p_L, t, shift=np.zeros(3), ids=None, jump=None):
    """The points seen from the left camera moved by `shift` (in L, no rotation): exact
    rectified pixels; `jump`: (index, px) added to one track's left pixel."""
    q = p_L - shift
    uv = np.column_stack([rig.fx * q[:, 0] / q[:, 2] + rig.cx, rig.fy * q[:, 1] / q[:, 2] + rig.cy])
    u_right = uv[:, 0] - rig.fx * rig.baseline / q[:, 2]
    if jump is not None:
        uv[jump[0]] += jump[1]
        u_right[jump[0]] += jump[1][0]
    inside = ((uv[:, 0] >= 0) & (uv[:, 0] <= rig.width - 1) & (uv[:, 1] >= 0)
              & (uv[:, 1] <= rig.height - 1))
    ids = np.arange(len(p_L)) if ids is None else ids
    return StereoFeatures(t, ids[inside], uv[inside], u_right[inside],
                          np.linspace(1.0, 0.0, len(p_L))[inside])


def test_the_first_frame_takes_tracks_as_the_detector_would():
    rig, p_L = scene(far=100)
    p = FrontEndParams()
    fe = StereoFrontEnd(rig, p)
    f = features(rig, p_L, 0.0)
    frame = fe.process_tracks(0.0, f)
    assert frame.keyframe and frame.n_new == len(frame.ids) == p.max_features
    uv = frame.uv
    assert np.all(uv >= p.border_px)
    assert np.all((uv[:, 0] < rig.width - p.border_px) & (uv[:, 1] < rig.height - p.border_px))
    gaps = np.linalg.norm(uv[:, None] - uv[None], axis=2) + np.eye(len(uv)) * 1e9
    assert gaps.min() >= p.min_distance_px
    gx, gy = p.grid
    cells = (uv[:, 1] // (rig.height / gy)).astype(int) * gx + (uv[:, 0] // (rig.width / gx))
    assert np.bincount(cells.astype(int)).max() <= int(np.ceil(p.max_features / (gx * gy)))
    # stereo columns are the measured ones; beyond max_depth a point is a mono observation
    at = lookup(f.track_ids, fe._mids)
    z = p_L[f.track_ids[at], 2]
    far = z > p.max_depth_m
    assert np.any(far) and np.all(np.isnan(frame.u_right[far]))
    np.testing.assert_allclose(frame.uv[~far, 0] - frame.u_right[~far],
                               rig.fx * rig.baseline / z[~far], atol=1e-3)   # float32 px


def test_a_track_that_jumps_is_rejected_by_ransac_and_not_taken_back():
    rig, p_L = scene()
    fe = StereoFrontEnd(rig, FrontEndParams())
    first = fe.process_tracks(0.0, features(rig, p_L, 0.0))
    victim = int(lookup(np.arange(len(p_L)), fe._mids[:1])[0])     # the first track's point
    moved = features(rig, p_L, 1 / 30, shift=np.array([0.05, 0.0, 0.0]),
                     jump=(victim, np.array([0.0, 12.0])))
    second = fe.process_tracks(1 / 30, moved, R_prev_cur=np.eye(3))
    assert first.ids[0] not in second.ids
    assert len(second.ids) >= len(first.ids) - 5           # the others follow their points
    # a later keyframe does not take the rejected track back while its id goes on
    later = features(rig, p_L, 1.0, shift=np.array([0.1, 0.0, 0.0]),
                     jump=(victim, np.array([0.0, 12.0])))
    third = fe.process_tracks(1.0, later, R_prev_cur=np.eye(3))
    assert third.keyframe and victim not in fe._mids


def test_lookup_and_spread_out_agree_with_brute_force():
    rng = np.random.default_rng(4)
    keys = rng.permutation(1000)[:300]
    queries = rng.integers(0, 1000, 200)
    at = lookup(keys, queries)
    for q, i in zip(queries, at):
        assert (i == -1 and q not in keys) or keys[i] == q
    existing = rng.uniform(0, 200, (20, 2))
    candidates = rng.uniform(0, 200, (300, 2))
    kept = spread_out(candidates, existing, 12.0)
    expected, chosen = [], list(existing)
    for i, c in enumerate(candidates):
        if all(np.linalg.norm(c - e) >= 12.0 for e in chosen):
            expected.append(i)
            chosen.append(c)
    assert kept.tolist() == expected


@pytest.mark.slow
def test_a_short_flight_on_measurement_level_sensors_keeps_the_vio_near_the_truth(tmp_path):
    """diagrams/vio_flight.yaml for 14 s (rest, take-off, the first 4 m leg) with the
    measurement-level cameras: the VIO closes the loop and its position error stays small."""
    from vioquad_drake.config.scenario import load_scenario
    from vioquad_drake.core.paths import DIAGRAMS_DIR
    from vioquad_drake.stack.simulate import simulate
    scenario = load_scenario(DIAGRAMS_DIR / "vio_flight.yaml", ["sensors.model=measurement"])
    scenario.duration = 14.0
    summary = simulate(scenario, tmp_path)
    log = np.load(tmp_path / "log.npz")
    truth, estimate = log["true_state"], log["state_estimate"]
    assert truth[:, 0].max() > 3.0                       # it flew the leg
    error = np.linalg.norm(estimate[:, 0:3] - truth[:, 0:3], axis=1)
    assert error.max() < 0.25, f"VIO position error up to {error.max():.3f} m"
    assert summary["vio_ate_rmse_m"] < 0.1


def test_a_capture_that_measures_nothing_ends_the_tracks_without_an_error():
    """The scene out of view (a vehicle tumbling, the camera at the sky): an empty capture."""
    rig, p_L = scene()
    fe = StereoFrontEnd(rig, FrontEndParams())
    assert len(fe.process_tracks(0.0, features(rig, p_L, 0.0)).ids) > 0
    empty = fe.process_tracks(1 / 30, StereoFeatures(1 / 30), R_prev_cur=np.eye(3))
    assert len(empty.ids) == 0
    # tracks start again at the next keyframe (at the latest keyframe_max_interval_s later)
    t = 1 / 30 + FrontEndParams().keyframe_max_interval_s
    again = fe.process_tracks(t, features(rig, p_L, t), R_prev_cur=np.eye(3))
    assert again.keyframe and len(again.ids) > 0
