"""The AprilTag landing pad: its layout (quiet zones, sizes, YAML = design), its texture and PDF,
decodability from 3 m down to a camera 0.1 m above it, the corner order of both detectors,
and the pad's pose and motion in the simulated world (a moving platform the vehicle rides)."""

import math
import re
import subprocess
import sys

import cv2
import numpy as np
import pupil_apriltags
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from vioquad_drake.pad_layout import (CELLS, PUPIL_FROM_OPENCV, load_pad_layout,
                                      multiscale_layout)
from vioquad_drake.pad_motion import line_coordinate, path_offset
from vioquad_drake.paths import MODELS_DIR, REPO_ROOT
from vioquad_drake.render_rig import RenderRig
from vioquad_drake.scenario import PadMotionConfig, Scenario, scenario_from_text
from vioquad_drake.world import pad_pose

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
    subprocess.run([sys.executable, str(REPO_ROOT / "tools" / "make_landing_pad.py"),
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
    return RenderRig(scenario)


def pupil_detect(grey):
    detector = pupil_apriltags.Detector(families="tag36h11", quad_decimate=1.0)
    return {d.tag_id: d.corners for d in detector.detect(grey)}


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
    X_WA = pad_pose(down_rig.scenario.pad)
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


# ---- the pad in the simulated world ---------------------------------------------------------

def pad_world(text, seconds, vehicle_on_pad=False):
    """SimVehicle (no sensors) with the scenario's pad; returns times, pad states and body
    states sampled every 0.1 s."""
    from vioquad_drake.sim_vehicle import SimVehicle
    scenario = scenario_from_text(text)
    builder = DiagramBuilder()
    vehicle = builder.AddNamedSystem("vehicle", SimVehicle(scenario))
    control = builder.AddSystem(ConstantVectorSource([9.81, 0.0, 0.0, 0.0]))
    command = builder.AddSystem(ConstantVectorSource([0.0, 0.0, 0.0]))
    builder.Connect(control.get_output_port(), vehicle.GetInputPort("control"))
    builder.Connect(command.get_output_port(), vehicle.GetInputPort("vehicle_command"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    vc = vehicle.GetMyMutableContextFromRoot(context)
    if vehicle_on_pad:
        top = pad_pose(scenario.pad).translation()
        vehicle.set_body_state(vc, top + [0.0, 0.0, vehicle.params.rest_height + 0.002])
    times, pads, bodies = [], [], []
    for t in np.arange(0.0, seconds + 1e-9, 0.1):
        simulator.AdvanceTo(t)
        times.append(t)
        pads.append(vehicle.GetOutputPort("true_pad_state").Eval(vc).copy())
        bodies.append(vehicle.GetOutputPort("true_state").Eval(vc).copy())
    return np.array(times), np.array(pads), np.array(bodies), scenario, vehicle


def test_still_pad_state_is_the_scenario_pose():
    _, pads, _, scenario, _ = pad_world("pad: {position: [1.0, 2.0, 0.0], yaw: 0.5}\n", 0.2)
    np.testing.assert_allclose(pads[-1, 0:3], [1.0, 2.0, 0.0])
    np.testing.assert_allclose(pads[-1, 3:6], 0.0)
    np.testing.assert_allclose(pads[-1, 6:10], [math.cos(0.25), 0, 0, math.sin(0.25)], atol=1e-12)


def test_raised_still_pad_carries_the_vehicle():
    _, pads, bodies, _, vehicle = pad_world("pad: {position: [2.0, 2.0, 0.3]}\n", 1.0,
                                            vehicle_on_pad=True)
    assert pads[-1, 2] == pytest.approx(0.3)
    assert bodies[-1, 2] == pytest.approx(0.3 + vehicle.params.rest_height, abs=2e-3)


@pytest.mark.parametrize("kind", ["line", "circle"])
def test_moving_pad_follows_its_path_and_the_vehicle_rides_it(kind):
    text = (f"pad: {{position: [2.0, 2.0, 0.0], yaw: 0.3, motion: {{kind: {kind}, speed: 0.4, "
            "extent: 0.6, heading: 0.5, turn_accel: 1.0}}\n")
    t, pads, bodies, scenario, vehicle = pad_world(text, 5.0, vehicle_on_pad=True)
    motion = scenario.pad.motion
    expected = np.array([path_offset(motion, ti)[0] for ti in t]) + [2.0, 2.0]
    expected_v = np.array([path_offset(motion, ti)[1] for ti in t])
    np.testing.assert_allclose(pads[:, 0:2], expected, atol=0.01)
    np.testing.assert_allclose(pads[:, 3:5], expected_v, atol=0.03)
    np.testing.assert_allclose(pads[:, 2], motion.platform_height, atol=1e-3)   # A on top
    np.testing.assert_allclose(pads[:, 6:10], np.tile([math.cos(0.15), 0, 0, math.sin(0.15)],
                                                      (len(t), 1)), atol=1e-6)
    # The path itself: speed and extent as told.
    speeds = np.linalg.norm(expected_v, axis=1)
    radii = np.linalg.norm(expected - [2.0, 2.0], axis=1)
    if kind == "line":
        assert speeds.max() == pytest.approx(0.4)
        assert radii.max() == pytest.approx(0.6, abs=0.02)
        direction = (expected - [2.0, 2.0]) @ [math.cos(0.5), math.sin(0.5)]
        np.testing.assert_allclose(np.abs(direction), radii, atol=1e-9)   # on the line
    else:
        np.testing.assert_allclose(speeds[t >= 0.4], 0.4)      # after the 0.4 s run-up
        np.testing.assert_allclose(radii, 0.6)
    # The vehicle, resting on the platform, is carried along.
    rel = bodies[:, 0:2] - pads[:, 0:2]
    assert np.abs(rel - rel[0]).max() < 0.02
    np.testing.assert_allclose(bodies[10:, 2], motion.platform_height + vehicle.params.rest_height,
                               atol=3e-3)


def test_line_profile_reverses_smoothly_at_the_ends():
    """Constant speed in the middle, constant deceleration at the ends, period as computed."""
    e, v, a = 1.0, 0.5, 0.5
    t = np.linspace(0.0, 30.0, 30001)
    s, s_dot = np.array([line_coordinate(ti, e, v, a) for ti in t]).T
    assert s.max() == pytest.approx(e, abs=1e-6) and s.min() == pytest.approx(-e, abs=1e-6)
    np.testing.assert_allclose(np.gradient(s, t)[1:-1], s_dot[1:-1], atol=2e-3)
    assert np.abs(np.diff(s_dot) / np.diff(t)).max() <= a + 1e-6
    assert line_coordinate(0.0, e, v, a) == pytest.approx((-e, 0.0))     # from rest at an end
    # Too short to reach the speed: the peak is sqrt(2 a e).
    _, fast = np.array([line_coordinate(ti, 0.1, 5.0, a) for ti in t]).T
    assert np.abs(fast).max() == pytest.approx(math.sqrt(2 * a * 0.1), rel=1e-3)
    assert path_offset(PadMotionConfig(kind="still"), 3.0)[0].tolist() == [0.0, 0.0]


def test_a_path_through_the_walls_is_a_scenario_error():
    from vioquad_drake.scenario_loader import ScenarioError
    with pytest.raises(ScenarioError, match="pad.motion.extent"):
        pad_world("pad: {position: [8.0, 2.0, 0.0], motion: {kind: circle, extent: 1.0}}\n", 0.0)
