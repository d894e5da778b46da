"""Tag detection and the joint PnP on rendered images of the pad, against the true pad pose."""

import math

import cv2
import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix

from vioquad_drake.config.scenario import PadEstimatorConfig
from vioquad_drake.estimation.pad.pad_pose import solve_pad_pose
from vioquad_drake.estimation.pad.tag_detection import (TagDetection, decimation_for_distance,
                                                        gate_border, gate_ids, make_backend,
                                                        to_gray)
from vioquad_drake.vehicle.pose_renderer import PoseRenderer

from tests.pad_scenes import camera_over_pad, make_scenario, yaw_error

MIN_PX = PadEstimatorConfig().min_decimated_tag_px
HEIGHTS = (0.1, 0.2, 0.4, 0.7, 1.0, 1.5, 2.0, 2.5, 3.0)
# (tilt deg, tilt azimuth, camera yaw, pad-centre pixel offset from the principal point)
VARIANTS = ((25.0, 0.3, 0.4, (110.0, -70.0)), (12.0, 2.2, -1.9, (-60.0, 55.0)))


@pytest.fixture(scope="module")
def renderer():
    s = make_scenario()
    return PoseRenderer(s.vehicle, s.world, s.pad, s.sensors)


@pytest.fixture(scope="module")
def frames(renderer):
    """(height, tilt_deg, X_CA true, grey image) over heights 0.1-3 m and tilts to 25 deg."""
    K = renderer.camera_model.intrinsics.K
    out = []
    for h in HEIGHTS:
        for tilt, azimuth, yaw, (du, dv) in VARIANTS:
            pixel = (K[0, 2] + du * min(1.0, h), K[1, 2] + dv * min(1.0, h))
            X_WC = camera_over_pad(renderer.X_WA, K, h, math.radians(tilt), azimuth, yaw, pixel)
            image = to_gray(renderer.render_camera(X_WC))
            out.append((h, tilt, X_WC.inverse() @ renderer.X_WA, image))
    return out


@pytest.fixture(scope="module", params=["apriltag3", "opencv"])
def backend(request):
    return make_backend(request.param, threads=2)


def fit_frame(backend, layout, K, X_CA_true, image, decimate=None):
    rng = float(np.linalg.norm(X_CA_true.translation()))
    if decimate is None:
        decimate = decimation_for_distance(rng, K[0, 0], max(t.size for t in layout.tags),
                                           MIN_PX)
    kept, foreign = gate_ids(backend.detect(image, decimate), layout)
    kept = gate_border(kept, image.shape[1], image.shape[0])
    return solve_pad_pose(kept, layout, K), kept, foreign


def test_pose_accuracy_over_heights_and_tilts(renderer, frames, backend):
    """Position error < 1 % of range + 1 cm and yaw error < 1 deg, 0.1-3 m, tilts to 25 deg,
    pad off-centre; both at the decimation chosen by distance and at the search decimation."""
    K = renderer.camera_model.intrinsics.K
    worst = []
    for h, tilt, X_CA, image in frames:
        rng = np.linalg.norm(X_CA.translation())
        for decimate in (None, 2.0):
            fit, kept, _ = fit_frame(backend, renderer.layout, K, X_CA, image, decimate)
            assert fit is not None, f"{backend.name}: no pad at h={h} tilt={tilt} dec={decimate}"
            err = np.linalg.norm(fit.X_CA.translation() - X_CA.translation())
            yaw = math.degrees(abs(yaw_error(fit.X_CA.rotation(), X_CA.rotation())))
            worst.append(err / (0.01 * rng + 0.01))
            assert err < 0.01 * rng + 0.01, f"{backend.name} h={h} tilt={tilt}: {err:.4f} m"
            assert yaw < 1.0, f"{backend.name} h={h} tilt={tilt}: yaw error {yaw:.3f} deg"
            # The fit's own uncertainty is finite and not wildly off the error.
            sd = np.sqrt(np.diag(fit.covariance)[3:])
            assert np.all(np.isfinite(fit.covariance)) and np.all(sd < 0.05 * rng + 0.01)


def test_corners_follow_layout_order_and_pixel_convention(renderer, frames, backend):
    """Detected corners land on the projected layout corners (same order, centre of the
    top-left pixel = (0, 0)): no half-pixel shift, no corner permutation."""
    K = renderer.camera_model.intrinsics.K
    offsets = []
    for h, tilt, X_CA, image in frames[4:12]:
        kept = gate_ids(backend.detect(image, 1.0), renderer.layout)[0]
        for d in gate_border(kept, image.shape[1], image.shape[0]):
            p_C = np.array([X_CA.multiply(c) for c in renderer.layout.tag(d.tag_id).corners_A])
            uv = (K @ (p_C / p_C[:, 2:]).T).T[:, :2]
            offsets.append(d.corners - uv)
    offsets = np.concatenate(offsets)
    assert len(offsets) >= 40
    assert np.all(np.abs(offsets.mean(axis=0)) < 0.15), offsets.mean(axis=0)
    assert np.sqrt(np.mean(offsets**2)) < 0.5


def test_pad_partly_out_of_view(renderer):
    """The pad centre outside the image at 0.5 m: estimated from the tags left in view."""
    K = renderer.camera_model.intrinsics.K
    backend = make_backend("apriltag3")
    for pixel in ((-60.0, 240.0), (320.0, 540.0)):
        X_WC = camera_over_pad(renderer.X_WA, K, 0.5, math.radians(8.0), 1.0, 0.7, pixel)
        X_CA = X_WC.inverse() @ renderer.X_WA
        fit, kept, _ = fit_frame(backend, renderer.layout, K, X_CA,
                                 to_gray(renderer.render_camera(X_WC)))
        assert fit is not None
        assert 2 <= len(kept) < len(renderer.layout.tags) // 2
        rng = np.linalg.norm(X_CA.translation())
        assert np.linalg.norm(fit.X_CA.translation() - X_CA.translation()) < 0.01 * rng + 0.01
        assert math.degrees(abs(yaw_error(fit.X_CA.rotation(), X_CA.rotation()))) < 1.0


@pytest.mark.slow      # by CPU time (> 4 s): make test-fast leaves it out
def test_no_false_detection_without_the_pad():
    """200 rendered frames of the textured world with the pad removed, 0.3-3 m, tilted: no
    pad tag and no pad fit from either backend at the search or the altitude decimation."""
    s = make_scenario()
    renderer = PoseRenderer(s.vehicle, s.world, s.pad, s.sensors, with_pad=False)
    K = renderer.camera_model.intrinsics.K
    backends = [make_backend(n) for n in ("apriltag3", "opencv")]
    rng = np.random.default_rng(7)
    layout = renderer.layout
    decoded = 0
    for i in range(200):
        h = rng.uniform(0.3, 3.0)
        tilt = math.radians(rng.uniform(0.0, 25.0))
        az = rng.uniform(0.0, 2 * math.pi)
        R = (RotationMatrix(RollPitchYaw(tilt * math.cos(az), tilt * math.sin(az), 0.0))
             @ RotationMatrix(RollPitchYaw(math.pi, 0.0, rng.uniform(-math.pi, math.pi))))
        X_WC = RigidTransform(R, [rng.uniform(-1.0, 8.0), rng.uniform(-1.0, 8.0), h])
        image = to_gray(renderer.render_camera(X_WC))
        decimate = decimation_for_distance(h, K[0, 0], 0.34, MIN_PX)
        for backend in backends:
            for dec in {2.0, decimate}:
                detections = backend.detect(image, dec)
                decoded += len(detections)
                kept, _ = gate_ids(detections, layout)
                assert not kept, f"frame {i}: {backend.name}: pad ids {[d.tag_id for d in kept]}"
                assert solve_pad_pose(kept, layout, K) is None
    assert decoded <= 2, f"{decoded} tags decoded in a world without tags"


def test_foreign_tags_and_outlier_corners_are_gated(renderer, frames):
    """A tag36h11 marker that is not on the pad is decoded and dropped; a pad tag whose
    corners are displaced 10 px is dropped from the joint fit, which stays accurate."""
    K = renderer.camera_model.intrinsics.K
    h, tilt, X_CA, image = frames[2 * HEIGHTS.index(1.5)]
    image = image.copy()
    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
    marker = cv2.aruco.generateImageMarker(dictionary, 300, 48, borderBits=1)
    image[10:78, 10:78] = 255
    image[20:68, 20:68] = marker
    backend = make_backend("apriltag3")
    detections = backend.detect(image, 2.0)
    kept, foreign = gate_ids(detections, renderer.layout)
    assert foreign == [300]
    assert len(kept) >= 3
    moved = [TagDetection(d.tag_id, d.corners + (10.0 if k == 0 else 0.0), d.margin)
             for k, d in enumerate(kept)]
    fit = solve_pad_pose(moved, renderer.layout, K, max_reprojection_px=3.0)
    assert fit is not None and fit.rejected_ids == (kept[0].tag_id,)
    rng = np.linalg.norm(X_CA.translation())
    assert np.linalg.norm(fit.X_CA.translation() - X_CA.translation()) < 0.01 * rng + 0.01
    assert solve_pad_pose(moved[:1], renderer.layout, K, max_reprojection_px=3.0) is not None
    one_bad = [TagDetection(kept[0].tag_id, kept[0].corners + [[8.0, 0.0], [0.0, 0.0],
                                                               [0.0, 0.0], [0.0, 0.0]])]
    assert solve_pad_pose(one_bad, renderer.layout, K, max_reprojection_px=1.0) is None


def test_covariance_matches_corner_noise():
    """With Gaussian corner noise of known sigma, the fit's covariance predicts the spread of
    its errors (Monte Carlo, exact projections of the layout)."""
    from vioquad_drake.core.pad_layout import multiscale_layout
    layout = multiscale_layout(1.0)
    K = np.array([[317.07, 0.0, 319.5], [0.0, 317.07, 239.5], [0.0, 0.0, 1.0]])
    X_CA = RigidTransform(RollPitchYaw(math.pi + 0.15, -0.1, 0.6), [0.2, -0.1, 1.8])
    ids = [0, 1, 2, 3, 6, 8]
    clean = {}
    for i in ids:
        p = np.array([X_CA.multiply(c) for c in layout.tag(i).corners_A])
        clean[i] = (K @ (p / p[:, 2:]).T).T[:, :2]
    rng = np.random.default_rng(3)
    sigma = 0.6
    errors, covs = [], []
    for _ in range(300):
        dets = [TagDetection(i, clean[i] + rng.normal(0.0, sigma, (4, 2))) for i in ids]
        fit = solve_pad_pose(dets, layout, K, pixel_sigma_floor=0.01)
        dR = (fit.X_CA.rotation() @ X_CA.rotation().inverse()).ToAngleAxis()
        errors.append(np.concatenate([dR.axis() * dR.angle(), fit.X_CA.translation()
                                      - X_CA.translation()]))
        covs.append(fit.covariance)
    empirical = np.var(np.array(errors), axis=0)
    predicted = np.diag(np.mean(covs, axis=0))
    ratio = empirical / predicted
    assert np.all((ratio > 0.7) & (ratio < 1.4)), ratio


def test_world_covariance_adds_the_camera_pose_error():
    """An isotropic camera attitude/position error, propagated through X_WA = X_WC X_CA by
    Monte Carlo, has the covariance `covariance_in_world` predicts (lever arm of the range)."""
    from pydrake.common.eigen_geometry import AngleAxis

    from vioquad_drake.estimation.pad.pad_pose import covariance_in_world
    X_WC = RigidTransform(RollPitchYaw(math.pi + 0.2, 0.1, 0.7), [1.0, 2.0, 2.5])
    X_CA = RigidTransform(RollPitchYaw(0.1, -0.2, 0.4), [0.3, -0.2, 2.4])
    X_WA = X_WC @ X_CA
    rng = np.random.default_rng(5)
    sp, sa = 0.02, 0.01
    errors = []
    for _ in range(4000):
        w = rng.normal(0.0, sa, 3)
        R = RotationMatrix(AngleAxis(np.linalg.norm(w), w / np.linalg.norm(w))) @ X_WC.rotation()
        X = RigidTransform(R, X_WC.translation() + rng.normal(0.0, sp, 3)) @ X_CA
        dR = (X.rotation() @ X_WA.rotation().inverse()).ToAngleAxis()
        errors.append(np.concatenate([dR.axis() * dR.angle(),
                                      X.translation() - X_WA.translation()]))
    predicted = covariance_in_world(np.zeros((6, 6)), X_WC.rotation().matrix(),
                                    X_CA.translation(), sp, sa)
    empirical = np.cov(np.array(errors).T)
    scale = np.sqrt(np.outer(np.diag(predicted), np.diag(predicted)))
    assert np.all(np.abs(empirical - predicted) < 0.1 * scale)
