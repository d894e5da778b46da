"""The AprilTag landing pad: its layout (quiet zones, sizes, YAML = design), its texture and PDF,
decodability from 3 m down to a camera 0.1 m above it, the corner order of both detectors.
The pad's pose and motion in the simulated world are in test_pad_motion.py."""

import functools
import re
import subprocess
import sys

import cv2
import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw

from vioquad_drake.config.scenario import Scenario
from vioquad_drake.core.pad_layout import (CELLS, PUPIL_FROM_OPENCV, load_pad_layout,
                                           multiscale_layout)
from vioquad_drake.core.paths import MODELS_DIR, TOOLS_DIR
from vioquad_drake.estimation.pad.tag_detection import _pupil_detector_class
from vioquad_drake.vehicle.render_rig import RenderRig
from vioquad_drake.vehicle.world import pad_pose

PAD_DIR = MODELS_DIR / "landing_pad"


def test_layout_keeps_a_white_cell_around_every_tag_inside_the_pad():
    layout = multiscale_layout(1.0)
    assert len(set(layout.ids)) == len(layout.ids)
    boxes = []
    for tag in layout.tags:
        lo = np.asarray(tag.position[:2]) - tag.size / 2 - tag.cell
        hi = np.asarray(tag.position[:2]) + tag.size / 2 + tag.cell
        assert np.all(lo >= -0.5 - 1e-9) and np.all(hi <= 0.5 + 1e-9), tag.id
        boxes.append((lo, hi, tag.id))
    for i, (lo_a, hi_a, a) in enumerate(boxes):
        for lo_b, hi_b, b in boxes[i + 1:]:
            overlap = np.all(np.minimum(hi_a, hi_b) - np.maximum(lo_a, lo_b) > 1e-9)
            # Quiet zones may touch each other, never a neighbour's black square.
            tag_b = layout.tag(b)
            black_lo = np.asarray(tag_b.position[:2]) - tag_b.size / 2
            black_hi = black_lo + tag_b.size
            assert not np.all(np.minimum(hi_a, black_hi) - np.maximum(lo_a, black_lo) > 1e-9), \
                (a, b, overlap)
    assert sorted({round(t.size, 3) for t in layout.tags}) == [0.02, 0.05, 0.12, 0.34]


def test_committed_pad_is_the_tools_output(tmp_path):
    subprocess.run([sys.executable, str(TOOLS_DIR / "make_landing_pad.py"),
                    "--out", str(tmp_path)], check=True, capture_output=True)
    for name in ("pad_layout.yaml", "pad.obj", "pad.mtl"):
        assert (tmp_path / name).read_text() == (PAD_DIR / name).read_text(), name
    np.testing.assert_array_equal(cv2.imread(str(tmp_path / "pad.png")),
                                  cv2.imread(str(PAD_DIR / "pad.png")))
    loaded = load_pad_layout(PAD_DIR / "pad_layout.yaml")
    for a, b in zip(loaded.tags, multiscale_layout(1.0).tags):
        assert (a.id, a.size) == (b.id, b.size)
        np.testing.assert_allclose(a.corners_A, b.corners_A, atol=1e-9)


def test_layout_scales_with_the_pad_and_rejects_bad_files(tmp_path):
    big = load_pad_layout(PAD_DIR / "pad_layout.yaml", pad_size=2.0)
    assert big.tag(0).size == pytest.approx(0.68)
    np.testing.assert_allclose(big.tag(0).corners_A[0], [0.235, 0.915, 0.0])
    bad = (PAD_DIR / "pad_layout.yaml").read_text().replace("family: tag36h11", "family: tag25h9")
    (tmp_path / "bad.yaml").write_text(bad)
    with pytest.raises(ValueError, match="family"):
        load_pad_layout(tmp_path / "bad.yaml")
    with pytest.raises(FileNotFoundError, match="make_landing_pad"):
        load_pad_layout(tmp_path / "missing.yaml")


def test_texture_shows_every_tag_where_the_layout_says():
    """Decode the texture itself (seen from above: +x right, +y up): every id, at its place."""
    layout = load_pad_layout(PAD_DIR / "pad_layout.yaml")
    image = cv2.cvtColor(cv2.imread(str(PAD_DIR / "pad.png")), cv2.COLOR_BGR2GRAY)
    n = 2000
    small = cv2.resize(image, (n, n), interpolation=cv2.INTER_AREA)
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_APRILTAG
    corners, ids, _ = cv2.aruco.ArucoDetector(
        cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11), params).detectMarkers(small)
    found = {int(i): c[0] for c, i in zip(corners, ids.ravel())}
    assert sorted(found) == sorted(layout.ids)
    for tag_id, c in found.items():
        p = layout.tag(tag_id).corners_A
        expected = np.column_stack([(p[:, 0] + 0.5) * n - 0.5, (0.5 - p[:, 1]) * n - 0.5])
        np.testing.assert_allclose(c, expected, atol=1.0)     # 0.5 mm on the pad


def test_pdf_is_true_scale():
    pdf = (PAD_DIR / "pad.pdf").read_bytes()
    box = re.search(rb"/MediaBox\s*\[\s*0\s+0\s+([\d.]+)\s+([\d.]+)\s*\]", pdf)
    assert box is not None
    points_per_metre = 72 / 0.0254
    assert float(box.group(1)) == pytest.approx(points_per_metre, abs=0.1)
    assert float(box.group(2)) == pytest.approx(points_per_metre, abs=0.1)


@pytest.fixture(scope="module")
def down_rig():
    scenario = Scenario()
    scenario.sensors.stereo.enabled = False
    scenario.sensors.imu.enabled = False
    return RenderRig(scenario.vehicle, scenario.world, scenario.pad, scenario.sensors)


@functools.lru_cache(maxsize=1)
def pupil_detector():
    """One detector for the module, of the pad estimator's class that frees its tag family in
    order: pupil_apriltags' own Detector.__del__ segfaulted a CI worker once
    (pupil-labs/apriltags#46), and these tests built two per case."""
    return _pupil_detector_class()(families="tag36h11", quad_decimate=1.0)


def pupil_detect(grey):
    return {d.tag_id: d.corners for d in pupil_detector().detect(grey)}


def opencv_detect(grey):
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_APRILTAG
    corners, ids, _ = cv2.aruco.ArucoDetector(
        cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11), params).detectMarkers(grey)
    return {} if ids is None else {int(i): c[0] for c, i in zip(corners, ids.ravel())}


@pytest.mark.parametrize("height", [3.0, 1.0, 0.3, 0.1])
@pytest.mark.parametrize("offset", [0.0, 0.15])
def test_pad_is_decodable_from_3_m_to_0_1_m(down_rig, height, offset):
    """Camera `height` above the pad, level, the pad centre `offset` * height off the optical
    axis: both AprilTag 3 and OpenCV decode at least one whole tag, with no foreign id, and
    AprilTag 3's corners (in PUPIL_FROM_OPENCV order) land where the layout projects them."""
    X_WA = pad_pose(down_rig.vehicle.world.pad_config)
    layout = load_pad_layout(PAD_DIR / "pad_layout.yaml")
    camera = down_rig.camera_models["down"]
    p = X_WA.translation() + [offset * height, -0.5 * offset * height, height - camera.p_BC[2]]
    X_WB = RigidTransform(RollPitchYaw(0.0, 0.0, 0.4), p)
    grey = down_rig.grey("down", X_WB)
    for name, found in (("apriltag3", pupil_detect(grey)), ("opencv", opencv_detect(grey))):
        assert found, f"{name}: nothing decoded at {height} m"
        assert set(found) <= set(layout.ids), f"{name}: foreign ids {set(found) - set(layout.ids)}"
    for tag_id, corners in pupil_detect(grey).items():
        p_W = X_WA.multiply(layout.tag(tag_id).corners_A.T).T
        uv = np.array([camera.project(q, X_WB)[:2] for q in p_W])[list(PUPIL_FROM_OPENCV)]
        assert np.abs(corners - uv).max() < 1.0, tag_id


def test_smallest_tag_is_large_enough_at_0_1_m_and_the_largest_at_3_m():
    """Pixels per cell from the pinhole model: >= 4 for the biggest tag at 3 m and the tag at
    the centre fills less than the image height at 0.1 m."""
    fx = Scenario().sensors.down_camera.focal_x()
    layout = multiscale_layout(1.0)
    biggest = max(t.size for t in layout.tags)
    assert fx * biggest / CELLS / 3.0 >= 4.0
    centre = min(layout.tags, key=lambda t: np.linalg.norm(t.position))
    assert fx * centre.size / 0.1 < 480 / 2
