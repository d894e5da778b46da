"""Measurement-level cameras against geometry: a landmark straight ahead at a known depth
lands on the principal point with disparity fx b / Z; a tag corner where the rendered image's
detector finds it; a box between the camera and a landmark hides it; dropouts, track losses
and frame drops at their configured rates; the pad estimator fits the pad from them."""

import math

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw

from vioquad_drake.config.measurement_config import MeasurementConfig
from vioquad_drake.config.scenario import Scenario
from vioquad_drake.core.camera_model import CameraModel
from vioquad_drake.core.pad_layout import load_pad_layout
from vioquad_drake.core.paths import resolve
from vioquad_drake.vehicle.image_faults import frame_dropped
from vioquad_drake.vehicle.measurement_sensors import (Landmarks, OrientedBox, StereoFeatureSensor,
                                                       TagCornerSensor, TrackState,
                                                       decode_probability, make_landmarks,
                                                       segments_blocked, tag_cell_px,
                                                       visible_points)
from vioquad_drake.vehicle.sensors import right_camera_config
from vioquad_drake.vehicle.world import pad_pose

LEVEL = RigidTransform(RollPitchYaw(0.0, 0.0, 0.0), [0.0, 0.0, 1.5])


def quiet(**changes) -> MeasurementConfig:
    config = MeasurementConfig(pixel_std=0.0, outlier_rate=0.0, track_loss_rate=0.0,
                               tag_corner_std=0.0)
    for key, value in changes.items():
        setattr(config, key, value)
    return config


def stereo_sensor(points, normals, config, boxes=(), faults=None, seed=0):
    sc = Scenario().sensors
    left = CameraModel.from_camera_config(sc.stereo.camera)
    right = CameraModel.from_camera_config(right_camera_config(sc.stereo.camera,
                                                               sc.stereo.baseline))
    landmarks = Landmarks(np.asarray(points, float), np.asarray(normals, float),
                          np.linspace(1.0, 0.0, len(points)))
    return StereoFeatureSensor(0, left, right, config, landmarks, list(boxes), 0.05, 100.0,
                               30.0, 0.0, faults, seed), sc


def fresh_state(sensor):
    n = len(sensor.landmarks.points)
    return TrackState(np.full(n, -1, np.int64), np.zeros((n, 2)))


def test_a_landmark_ahead_lands_on_the_principal_point_with_disparity_fx_b_over_z():
    """Body x is the optical axis of the forward pair: a point Z ahead of the left camera's
    centre is at (cx, cy) in the left image and fx b / Z to the left in the right one."""
    sensor, sc = stereo_sensor([[0.0, 0.0, 0.0]], [[-1.0, 0.0, 0.0]], quiet())
    k = sensor.left.intrinsics
    c_W = sensor.left.X_WC(LEVEL).translation()
    for Z in (1.0, 3.0, 12.0):
        sensor.landmarks.points[0] = c_W + [Z, 0.0, 0.0]
        f = sensor.measure(fresh_state(sensor), LEVEL, 0.0, np.random.default_rng(0))
        assert len(f) == 1
        np.testing.assert_allclose(f.uv_left[0], [k.cx, k.cy], atol=1e-9)
        assert f.uv_left[0, 0] - f.u_right[0] == pytest.approx(k.fx * sc.stereo.baseline / Z,
                                                               rel=1e-9)


def test_a_box_between_the_camera_and_a_landmark_hides_it():
    sensor, _ = stereo_sensor([[5.0, 0.055, 1.5]], [[-1.0, 0.0, 0.0]], quiet())
    box = OrientedBox(RigidTransform([2.5, 0.0, 1.5]), np.array([0.2, 0.2, 0.2]))
    aside = OrientedBox(RigidTransform([2.5, 1.5, 1.5]), np.array([0.2, 0.2, 0.2]))
    for boxes, seen in (([], 1), ([box], 0), ([aside], 1)):
        sensor.boxes = sensor.boxes.of(boxes)
        assert len(sensor.measure(fresh_state(sensor), LEVEL, 0.0,
                                  np.random.default_rng(0))) == seen
    # its own surface does not hide it (landmarks sit just outside their box), a wall behind
    # the camera does not either, but the face turned away does
    wall = OrientedBox(RigidTransform([5.1, 0.0, 1.5]), np.array([0.1, 3.0, 3.0]))
    points = np.array([[5.0 - 1e-3, 0.055, 1.5], [5.2 + 1e-3, 0.055, 1.5]])
    normals = np.array([[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    camera = sensor.left
    mask, _ = visible_points(points, normals, camera, LEVEL, [wall], 1.4, 0.05, 100.0)
    assert mask.tolist() == [True, False]
    origin = camera.X_WC(LEVEL).translation()
    assert segments_blocked(origin, points, [wall]).tolist() == [False, True]


def test_the_world_landmarks_lie_on_surfaces_and_outside_boxes():
    box = OrientedBox(RigidTransform([1.0, 2.0, 0.5]), np.array([0.5, 0.5, 0.5]))
    ground = OrientedBox(RigidTransform([0.0, 0.0, -0.5]), np.array([100.0, 100.0, 0.5]))
    lm = make_landmarks([box], 20.0, seed=3, ground_box=ground, arena=(-2.0, 4.0))
    on_ground = np.abs(lm.points[:, 2] - 1e-3) < 1e-9
    local = np.abs(lm.points[~on_ground] - box.X_WG.translation())
    assert np.all(np.isclose(local.max(axis=1), 0.5 + 1e-3))        # on a face, just outside
    assert not np.any(np.all(np.abs(lm.points - [1.0, 2.0, 0.5]) < 0.5, axis=1))
    # about density x area: the ground (36 m^2 less the box's 1 m^2) and 5 faces of 1 m^2
    assert np.count_nonzero(on_ground) == pytest.approx(20.0 * 35.0, rel=0.15)
    assert np.count_nonzero(~on_ground) == pytest.approx(20.0 * 5.0, rel=0.3)


def test_track_loss_and_outliers_at_their_configured_rates():
    """From a still pose, each frame a track ends with probability track_loss_rate (its
    landmark gets a new id) and jumps with probability outlier_rate."""
    rng = np.random.default_rng(1)
    points = np.column_stack([np.full(400, 6.0), rng.uniform(-3, 3, 400), rng.uniform(0.2, 2.8,
                                                                                   400)])
    sensor, _ = stereo_sensor(points, np.tile([-1.0, 0.0, 0.0], (400, 1)),
                              quiet(track_loss_rate=0.05, outlier_rate=0.02))
    state = fresh_state(sensor)
    first = sensor.measure(state, LEVEL, 0.0, np.random.default_rng(0))
    n = len(first)
    ended = jumped = 0
    previous = first
    frames = 60
    for k in range(1, frames + 1):
        f = sensor.measure(state, LEVEL, k / 30.0, np.random.default_rng(k))
        same = np.isin(f.track_ids, previous.track_ids)
        ended += np.count_nonzero(~same)
        at = {i: j for j, i in enumerate(previous.track_ids)}
        moved = [np.linalg.norm(f.uv_left[j] - previous.uv_left[at[i]])
                 for j, i in enumerate(f.track_ids) if i in at]
        jumped += int(np.count_nonzero(np.array(moved) > 2.5))
        previous = f
    trials = n * frames
    for count, p in ((ended, 0.05), (jumped, 0.02 * 0.95)):
        assert abs(count - p * trials) < 4.0 * math.sqrt(p * (1 - p) * trials), (count, p)


def test_decode_probability_is_half_at_the_minimum_cell_and_falls_with_blur():
    assert decode_probability(2.0, 0.0, 2.0, 0.5, 0.5) == pytest.approx(0.5)
    assert decode_probability(6.0, 0.0, 2.0, 0.5, 0.5) > 0.99
    assert decode_probability(6.0, 8.0, 2.0, 0.5, 0.5) == pytest.approx(0.5)
    square = np.array([[0.0, 0.0], [16.0, 0.0], [16.0, 16.0], [0.0, 16.0]])
    assert tag_cell_px(square) == pytest.approx(2.0)


def tag_sensor(config, faults=None, seed=0):
    scenario = Scenario()
    layout = load_pad_layout(resolve(scenario.pad.layout), scenario.pad.size)
    X_WA = pad_pose(scenario.pad)
    camera = CameraModel.from_camera_config(scenario.sensors.down_camera)
    sensor = TagCornerSensor(0, camera, config, layout, lambda poses: X_WA, [], 0.02, 30.0, 0.0,
                             faults, seed)
    return sensor, X_WA, layout, camera


def test_tag_dropouts_at_their_probability():
    """Seen from the height where the 5 cm tags' cells are tag_min_cell_px wide, those tags
    are decoded half the time, the larger ones in view always, the smaller ones never."""
    config = quiet()
    sensor, X_WA, layout, camera = tag_sensor(config)
    small = sorted({t.size for t in layout.tags})[1]
    height = camera.intrinsics.fx * small / 8.0 / config.tag_min_cell_px
    X_WB = RigidTransform(RollPitchYaw(0.0, 0.0, 0.0), X_WA.translation() + [0, 0, height])
    counts, frames = {}, 400
    for k in range(frames):
        for tag_id, _ in sensor.measure(X_WB, X_WA, k / 30.0, np.random.default_rng(k)).tags:
            counts[tag_id] = counts.get(tag_id, 0) + 1
    for tag in layout.tags:
        uv, depth = camera.project_many(X_WA.multiply(tag.corners_A.T).T, X_WB.translation(),
                                        X_WB.rotation().matrix())
        p = decode_probability(tag_cell_px(uv), 0.0, config.tag_min_cell_px,
                               config.tag_softness_px, config.tag_blur_weight)
        if not np.all(camera.in_image(uv, depth)):
            p = 0.0                         # out of the image: never reported
        if tag.size == small:
            assert 0.3 < p < 0.7            # the premise: a small tag near its threshold
        assert abs(counts.get(tag.id, 0) - p * frames) <= 4.0 * math.sqrt(
            p * (1 - p) * frames) + 1.0, (tag.id, counts.get(tag.id, 0), p)


def test_frames_drop_as_on_the_rendered_path_and_occlusions_empty_the_tags():
    from pydrake.common.value import AbstractValue
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantValueSource

    from vioquad_drake.config.scenario import FaultsConfig, OcclusionInterval
    faults = FaultsConfig(dropped_frame_fraction=0.3,
                          tag_occlusions=[OcclusionInterval(start=1.0, end=2.0)])
    sensor, X_WA, _, _ = tag_sensor(quiet(), faults, seed=7)
    builder = DiagramBuilder()
    builder.AddSystem(sensor)
    above = RigidTransform(X_WA.translation() + [0.0, 0.0, 1.0])
    poses = builder.AddSystem(ConstantValueSource(AbstractValue.Make([above])))
    builder.Connect(poses.get_output_port(), sensor.GetInputPort("body_poses"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = sensor.GetMyContextFromRoot(simulator.get_context())
    kept, frames = [], 90
    for k in range(frames):
        simulator.AdvanceTo(k / 30.0 + 1e-4)
        value = sensor.GetOutputPort("down_tag_corners").Eval(context)
        if abs(value.capture_time - k / 30.0) < 1e-9:
            kept.append(k)
            assert (len(value.tags) == 0) == (1.0 <= k / 30.0 <= 2.0)
    expected = [k for k in range(frames) if not frame_dropped(7, 0, k, 0.3)]
    assert kept == expected


@pytest.mark.slow
def test_measured_tag_corners_match_the_rendered_frames_detection():
    """One rendered down frame and the measurement-level corners of the same pose: the pad
    estimator's detector finds each well-resolved corner within a pixel of where the
    measurement puts it."""
    from vioquad_drake.estimation.pad.tag_detection import make_backend
    from vioquad_drake.vehicle.render_rig import RenderRig
    scenario = Scenario()
    scenario.sensors.imu.enabled = False
    scenario.sensors.stereo.enabled = False
    rig = RenderRig(scenario.vehicle, scenario.world, scenario.pad, scenario.sensors)
    sensor, X_WA, layout, camera = tag_sensor(quiet(tag_min_cell_px=0.5))
    X_WB = RigidTransform(RollPitchYaw(0.1, -0.05, 0.4), X_WA.translation() + [0.2, -0.1, 1.3])
    found = {d.tag_id: d.corners for d in make_backend("apriltag3").detect(
        rig.grey("down", X_WB), 1.0)}
    measured = dict(sensor.measure(X_WB, X_WA, 0.0, np.random.default_rng(0)).tags)
    common = [i for i in found if i in measured and tag_cell_px(measured[i]) > 4.0]
    assert len(common) >= 3, (sorted(found), sorted(measured))
    worst = max(float(np.abs(found[i] - measured[i]).max()) for i in common)
    assert worst < 1.0, f"a measured corner is {worst:.2f} px from the detected one"


def test_measurement_level_cameras_are_refused_on_hardware():
    from vioquad_drake.config.loader import ScenarioError
    from vioquad_drake.stack.build import build_diagram
    scenario = Scenario()
    scenario.vehicle.kind, scenario.sensors.model = "mavlink", "measurement"
    with pytest.raises(ScenarioError, match="sensors.model"):
        build_diagram(scenario)
