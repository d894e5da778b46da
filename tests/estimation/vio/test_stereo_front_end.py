"""GtsamVio's front end (OpenCV) against exact geometry: images ray-cast from a textured room
(vio_synthetic) with known depth at every pixel, through ideal and distorted cameras."""

import numpy as np
import pytest

from vioquad_drake.estimation.vio.stereo_front_end import (FrontEndParams, StereoFrontEnd,
                                                           two_point_ransac)
from vioquad_drake.estimation.vio.stereo_rig import StereoRig

from tests.vio_synthetic import TexturedRoom, pixel_rays, scenario_stereo


def rot_z(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


@pytest.fixture(scope="module")
def scene():
    model, baseline, rig = scenario_stereo()
    room = TexturedRoom(seed=3)
    rays = pixel_rays(model.intrinsics.K, None, rig.width, rig.height)
    T_BL = model.X_BC.GetAsMatrix4()

    def render(p_WB, R_WB):
        """(left, right, left depth) for the body at p_WB, R_WB."""
        R_WL, p_WL = R_WB @ T_BL[:3, :3], p_WB + R_WB @ T_BL[:3, 3]
        shape = (rig.height, rig.width)
        left, depth = room.render(rays, shape, R_WL, p_WL)
        right, _ = room.render(rays, shape, R_WL, p_WL + R_WL[:, 0] * baseline)
        return left, right, depth, R_WL, p_WL
    return rig, render, room


def smooth_depth(depth, uv, radius=3):
    """Depth at rounded pixels, NaN where the neighbourhood spans a depth edge."""
    out = np.full(len(uv), np.nan)
    h, w = depth.shape
    for i, (u, v) in enumerate(np.round(uv).astype(int)):
        patch = depth[max(v - radius, 0):v + radius + 1, max(u - radius, 0):u + radius + 1]
        if np.all(np.isfinite(patch)) and patch.max() - patch.min() < 0.02 * patch.min():
            out[i] = depth[v, u]
    return out


def test_stereo_disparity_is_fx_b_over_depth(scene):
    rig, render, _ = scene
    left, right, depth, _, _ = render(np.array([0.5, 0.5, 1.5]), rot_z(0.4))
    frame = StereoFrontEnd(rig).process(0.0, left, right)
    assert frame.keyframe and len(frame.ids) >= 150
    stereo = np.isfinite(frame.u_right)
    assert np.mean(stereo) > 0.8
    z = smooth_depth(depth, frame.uv[stereo])
    ok = np.isfinite(z)
    d = frame.uv[stereo, 0] - frame.u_right[stereo]
    err = np.abs(d[ok] - rig.fx * rig.baseline / z[ok])
    assert ok.sum() >= 100
    assert np.median(err) < 0.1 and np.percentile(err, 95) < 0.5


def test_features_are_grid_bucketed(scene):
    rig, render, _ = scene
    left, right, _, _, _ = render(np.array([0.0, 1.0, 1.5]), rot_z(-0.2))
    params = FrontEndParams(max_features=96, grid=(8, 6))           # quota 2 per cell
    frame = StereoFrontEnd(rig, params).process(0.0, left, right)
    cells = ((frame.uv[:, 1] // (rig.height / 6)).astype(int) * 8
             + (frame.uv[:, 0] // (rig.width / 8)).astype(int))
    counts = np.bincount(cells, minlength=48)
    assert counts.max() <= 2
    assert np.mean(counts > 0) > 0.8                 # spread over the image, not clustered
    assert len(frame.ids) >= 80


def _track_yaw_spin(scene, use_rotation):
    """Spin in place at 3 rad/s (0.1 rad = 45 px per frame at 30 Hz); returns the fraction of
    the first frame's features still tracked after 6 frames, and their pixel errors."""
    rig, render, _ = scene
    p = np.array([1.0, 1.0, 1.5])
    fe = StereoFrontEnd(rig, FrontEndParams(keyframe_max_interval_s=10.0,
                                            keyframe_parallax_px=1e3))
    left, right, depth, R_WL0, p_WL0 = render(p, rot_z(0.0))
    f0 = fe.process(0.0, left, right)
    z0 = smooth_depth(depth, f0.uv)
    K_inv = np.linalg.inv(rig.K)
    points = {i: R_WL0 @ (K_inv @ [u, v, 1.0] * z) + p_WL0
              for i, (u, v), z in zip(f0.ids, f0.uv, z0) if np.isfinite(z)}
    R_prev = rot_z(0.0)
    for k in range(1, 7):
        R = rot_z(0.1 * k)
        left, right, _, R_WL, p_WL = render(p, R)
        frame = fe.process(k / 30.0, left, right, R_prev.T @ R if use_rotation else None)
        R_prev = R
    errors = []
    for i, uv in zip(frame.ids, frame.uv):
        if i in points:
            q = rig.K @ (R_WL.T @ (points[i] - p_WL))
            errors.append(np.linalg.norm(q[:2] / q[2] - uv))
    return len(errors) / len(points), np.array(errors)


def test_klt_uses_the_imu_rotation_as_prediction(scene):
    kept, errors = _track_yaw_spin(scene, use_rotation=True)
    assert kept > 0.5
    assert np.median(errors) < 0.3 and np.percentile(errors, 95) < 1.5
    kept_blind, _ = _track_yaw_spin(scene, use_rotation=False)
    assert kept_blind < 0.5 * kept


def test_two_point_ransac_rejects_outliers_with_known_rotation():
    rng = np.random.default_rng(0)
    n = 200
    points = np.column_stack([rng.uniform(-4, 4, n), rng.uniform(-2, 2, n), rng.uniform(2, 12, n)])
    R = rot_z(0.05) @ np.array([[1, 0, 0], [0, np.cos(0.03), -np.sin(0.03)],
                                [0, np.sin(0.03), np.cos(0.03)]])
    f_prev = points / points[:, 2:3]
    for t in (np.array([0.05, -0.02, 0.1]), np.zeros(3)):      # translating; pure rotation
        q = points @ R.T + t
        f_cur = q / q[:, 2:3]
        outlier = rng.random(n) < 0.2
        noisy = f_cur.copy()
        angle = rng.uniform(0, 2 * np.pi, outlier.sum())
        noisy[outlier, :2] += 8.0 / 450.0 * np.column_stack([np.cos(angle), np.sin(angle)])
        noisy[~outlier, :2] += rng.normal(0, 0.2 / 450.0, ((~outlier).sum(), 2))
        inliers = two_point_ransac(f_prev, noisy, R, 1.0 / 450.0, 64, rng)
        assert np.mean(inliers[~outlier]) > 0.95
        if np.any(t):
            # an outlier displaced along its epipolar line is undetectable: allow a few
            assert np.mean(inliers[outlier]) < 0.15
        else:
            # without translation any epipole fits the inliers, and the best one explains
            # some outliers: the keyframe PnP check (stereo depth) is what catches those
            assert np.mean(inliers[outlier]) < 0.4


def test_keyframes_by_time_at_rest_and_by_parallax_in_motion(scene):
    rig, render, _ = scene
    params = FrontEndParams(keyframe_parallax_px=12.0, keyframe_max_interval_s=0.3)
    left, right, _, _, _ = render(np.array([0.0, 0.0, 1.5]), rot_z(0.0))
    fe = StereoFrontEnd(rig, params)
    still = [fe.process(k / 30.0, left, right, np.eye(3)).keyframe for k in range(31)]
    assert np.flatnonzero(still).tolist() == [0, 9, 18, 27]          # every 0.3 s
    fe = StereoFrontEnd(rig, params)
    moving = []
    for k in range(16):                                             # 3 m/s sideways
        left, right, _, _, _ = render(np.array([0.0, 0.1 * k, 1.5]), rot_z(0.0))
        moving.append(fe.process(k / 30.0, left, right, np.eye(3)).keyframe)
    gaps = np.diff(np.flatnonzero(moving))
    assert len(gaps) >= 3 and np.all(gaps < 9)                       # parallax, not time


def test_rectification_of_a_distorted_pair(scene):
    """Radial-tangential distortion (EuRoC-like) and a 1 deg toe-in on the right camera:
    rectified, the disparities still give the true depth along the rectified ray."""
    rig0, _, room = scene
    K = rig0.K
    D = np.array([-0.28, 0.074, 2e-4, 1.8e-5])
    c, s = np.cos(np.radians(1.0)), np.sin(np.radians(1.0))
    T_L0R = np.eye(4)
    T_L0R[:3, :3] = np.array([[c, 0, -s], [0, 1, 0], [s, 0, c]])
    T_L0R[0, 3] = 0.11
    rig = StereoRig.from_calibration(752, 480, K, D, K, D, np.eye(4), T_L0R)
    assert rig.maps is not None and abs(rig.baseline - 0.11) < 1e-6
    rays = pixel_rays(K, D, 752, 480)
    R_WC, p_WC = np.array([[0, 0, 1.0], [-1, 0, 0], [0, -1, 0]]), np.array([0.0, 0.0, 1.5])
    left, _ = room.render(rays, (480, 752), R_WC, p_WC)
    right, _ = room.render(rays, (480, 752), R_WC @ T_L0R[:3, :3], p_WC + R_WC @ T_L0R[:3, 3])
    frame = StereoFrontEnd(rig).process(0.0, left, right)
    stereo = np.isfinite(frame.u_right)
    assert stereo.sum() >= 100
    uv = frame.uv[stereo]
    # the true depth along each rectified ray, cast from the rectified left camera
    R_WL = R_WC @ rig.R_IL
    ray_L = np.column_stack([(uv[:, 0] - rig.cx) / rig.fx, (uv[:, 1] - rig.cy) / rig.fy,
                             np.ones(len(uv))]).astype(np.float32)
    _, z = room.render(ray_L, (len(uv), 1), R_WL, p_WC)
    d = uv[:, 0] - frame.u_right[stereo]
    err = np.abs(d - rig.fx * rig.baseline / z.ravel())
    assert np.median(err) < 0.15 and np.percentile(err, 90) < 0.5


def test_keyframe_pnp_check_removes_tracks_drifting_along_epipolar_lines(scene):
    """Tracks that slid 4 px since the last keyframe (as KLT does on self-similar texture)
    are consistent frame to frame but not with their stereo depth: the keyframe check drops
    them and keeps the others."""
    rig, render, _ = scene
    fe = StereoFrontEnd(rig, FrontEndParams(keyframe_max_interval_s=10.0))
    p0, p1 = np.array([0.0, 0.0, 1.5]), np.array([0.0, 0.0, 1.65])    # climbing 15 cm
    left, right, _, _, _ = render(p0, rot_z(0.0))
    f0 = fe.process(0.0, left, right)
    left, right, _, _, _ = render(p1, rot_z(0.0))
    fe.process(0.1, left, right, np.eye(3))
    assert len(fe._ids) > 100
    drifting = fe._ids[::5].copy()
    fe._uv[::5, 1] += 4.0                  # vertical: along the epipolar lines of a climb
    T_kf_cur = np.eye(4)
    T_kf_cur[2, 3] = 0.15                  # the IMU's prediction of the climb (body z)
    T_cur_kf, cov, fraction, strict = fe._check_against_keyframe(T_kf_cur)
    assert strict                          # four in five tracks agree within 1 px
    kept = set(fe._ids.tolist())
    assert not kept & set(drifting.tolist())
    assert len(kept) > 0.9 * (len(f0.ids) - len(drifting)) * 0.9
    # what vision measured is the climb (the consistency test's measurement), within the
    # covariance it reports
    truth = np.linalg.inv(np.linalg.inv(rig.T_IL) @ T_kf_cur @ rig.T_IL)
    error = T_cur_kf[:3, 3] - truth[:3, 3]
    sigma = np.sqrt(np.diag(cov)[3:6])
    assert np.all(np.abs(error) < np.maximum(5 * sigma, 2e-3)) and np.all(sigma < 0.01)
    assert 0.7 < fraction < 0.9               # a fifth of the tracks were made to drift


def test_keyframe_pnp_check_still_measures_the_motion_through_pixel_noise(scene):
    """Track noise of 1 px (blur and sensor noise) leaves only ~40 % of the tracks within the
    1 px threshold of any pose: the check widens its threshold once instead of giving up, and
    what it measures is still the true climb, within the (wider) covariance it reports."""
    rig, render, _ = scene
    fe = StereoFrontEnd(rig, FrontEndParams(keyframe_max_interval_s=10.0))
    left, right, _, _, _ = render(np.array([0.0, 0.0, 1.5]), rot_z(0.0))
    fe.process(0.0, left, right)
    left, right, _, _, _ = render(np.array([0.0, 0.0, 1.65]), rot_z(0.0))
    fe.process(0.1, left, right, np.eye(3))
    n = len(fe._ids)
    fe._uv = fe._uv + np.random.default_rng(4).normal(0.0, 1.0, fe._uv.shape).astype(np.float32)
    T_kf_cur = np.eye(4)
    T_kf_cur[2, 3] = 0.15
    T_cur_kf, cov, fraction, strict = fe._check_against_keyframe(T_kf_cur)
    assert T_cur_kf is not None and fraction > 0.9 and not strict   # found by the retry
    truth = np.linalg.inv(np.linalg.inv(rig.T_IL) @ T_kf_cur @ rig.T_IL)
    error = T_cur_kf[:3, 3] - truth[:3, 3]
    sigma = np.sqrt(np.diag(cov)[3:6])
    assert np.all(np.abs(error) < 4 * sigma) and np.all(sigma < 0.02)
    assert len(fe._ids) > 0.9 * n              # the noise is not taken for outliers
