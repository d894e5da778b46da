"""The rendered cameras against the pinhole model: tag corners where the camera model projects
them (pins the pixel convention), stereo disparity fx b / Z, mounts and rates of docs/DESIGN.md."""

import math

import cv2
import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix

from vioquad_drake.config.loader import ScenarioError
from vioquad_drake.config.scenario import Scenario, scenario_from_text
from vioquad_drake.core.camera_model import DOWN_CAMERA_R_BC, CameraModel
from vioquad_drake.core.pad_layout import load_pad_layout
from vioquad_drake.core.paths import resolve
from vioquad_drake.vehicle.render_rig import RenderRig
from vioquad_drake.vehicle.sensors import right_camera_config
from vioquad_drake.vehicle.world import pad_pose


def detector():
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_APRILTAG
    return cv2.aruco.ArucoDetector(
        cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11), params)


@pytest.fixture(scope="module")
def rig():
    scenario = Scenario()
    scenario.sensors.imu.enabled = False
    return RenderRig(scenario.vehicle, scenario.world, scenario.pad, scenario.sensors)


@pytest.fixture(scope="module")
def pad(rig):
    pad = rig.vehicle.world.pad_config
    layout = load_pad_layout(resolve(pad.layout), pad.size)
    return pad_pose(pad), layout


def detect(grey):
    corners, ids, _ = detector().detectMarkers(grey)
    return {} if ids is None else {int(i): c[0] for c, i in zip(corners, ids.ravel())}


def worst_corner_error(found, layout, X_WA, camera, X_WB, min_side_px: float = 60.0):
    """(tags judged, largest |detected - projected| corner coordinate, px) over the detected
    tags whose projected sides are all at least `min_side_px`: small tags (a few px per cell,
    blurred by texture filtering) are located less precisely by any detector."""
    worst, checked = 0.0, 0
    for tag_id, corners in found.items():
        p_W = X_WA.multiply(layout.tag(tag_id).corners_A.T).T
        uv = np.array([camera.project(p, X_WB)[:2] for p in p_W])
        if min(np.linalg.norm(uv - np.roll(uv, 1, axis=0), axis=1)) < min_side_px:
            continue
        checked += 1
        worst = max(worst, float(np.abs(corners - uv).max()))
    return checked, worst


POSES = {   # body poses: (position, roll-pitch-yaw)
    "level": ((4.0, 4.0, 1.05), (0.0, 0.0, 0.3)),
    "tilted_20deg": ((4.2, 3.9, 1.2), (math.radians(20.0), 0.0, 1.0)),
    "pad_off_centre": ((3.8, 4.3, 0.55), (0.0, 0.0, -0.4)),   # pad centre at (445, 49) px
}


@pytest.mark.parametrize("name", list(POSES))
def test_tag_corners_where_the_camera_model_projects_them(rig, pad, name):
    X_WA, layout = pad
    position, rpy = POSES[name]
    X_WB = RigidTransform(RollPitchYaw(rpy), position)
    camera = rig.camera_models["down"]
    found = detect(rig.grey("down", X_WB))
    assert len(found) >= 4, f"{name}: only tags {sorted(found)} detected"
    assert set(found) <= set(layout.ids)
    checked, worst = worst_corner_error(found, layout, X_WA, camera, X_WB)
    assert checked >= 3
    assert worst < 0.5, f"{name}: a detected corner is {worst:.2f} px from its projection"


def test_a_half_pixel_shift_of_the_model_would_be_seen(rig, pad):
    """The check above is sharp enough to pin the convention: with Gazebo's principal point
    (320.5, 240.5) the same corners miss by about a pixel."""
    X_WA, layout = pad
    position, rpy = POSES["level"]
    X_WB = RigidTransform(RollPitchYaw(rpy), position)
    camera = rig.camera_models["down"]
    found = detect(rig.grey("down", X_WB))
    errors = []
    for tag_id, corners in found.items():
        p_W = X_WA.multiply(layout.tag(tag_id).corners_A.T).T
        uv = np.array([camera.project(p, X_WB)[:2] for p in p_W]) + 1.0
        errors.append(np.abs(corners - uv).max())
    assert min(errors) > 0.5


def test_stereo_disparity_is_fx_b_over_z(rig, pad):
    """Nose straight down over the pad, both forward cameras see its tags: each corner's
    disparity (u_left - u_right) equals fx b / Z, and its rows agree (a rectified pair)."""
    X_WA, layout = pad
    X_WB = RigidTransform(RollPitchYaw(0.0, math.pi / 2, 1.2), [4.0, 4.0, 1.6])
    left, right = rig.camera_models["stereo_left"], rig.camera_models["stereo_right"]
    found_l = detect(rig.grey("stereo_left", X_WB))
    found_r = detect(rig.grey("stereo_right", X_WB))
    common = sorted(set(found_l) & set(found_r))
    assert len(common) >= 3
    fx = left.intrinsics.fx
    baseline = float(np.linalg.norm(right.X_BC.translation() - left.X_BC.translation()))
    assert baseline == pytest.approx(0.11, abs=1e-9)
    for tag_id in common:
        for k, p_A in enumerate(layout.tag(tag_id).corners_A):
            p_C = left.X_WC(X_WB).inverse().multiply(X_WA.multiply(p_A))
            disparity = found_l[tag_id][k, 0] - found_r[tag_id][k, 0]
            assert disparity == pytest.approx(fx * baseline / p_C[2], abs=0.5)
            assert found_l[tag_id][k, 1] == pytest.approx(found_r[tag_id][k, 1], abs=0.5)


def test_mounts_and_intrinsics_are_design_md():
    s = Scenario().sensors
    down = CameraModel.from_camera_config(s.down_camera)
    k = down.intrinsics
    assert (k.width, k.height, k.fx, k.fy, k.cx, k.cy) == (640, 480, 317.07, 317.07, 319.5, 239.5)
    np.testing.assert_allclose(down.R_BC, DOWN_CAMERA_R_BC, atol=1e-12)
    np.testing.assert_allclose(down.p_BC, [0.0, 0.0, -0.05])
    assert s.down_camera.fps == 30.0
    left = CameraModel.from_camera_config(s.stereo.camera)
    right = CameraModel.from_camera_config(right_camera_config(s.stereo.camera, s.stereo.baseline))
    assert (left.intrinsics.width, left.intrinsics.height) == (752, 480)
    assert 2 * math.degrees(math.atan(376 / left.intrinsics.fx)) == pytest.approx(80.0)
    # Looking forward (optical z = body x), image right = body -y; right camera 0.11 m to -y.
    np.testing.assert_allclose(left.R_BC[:, 2], [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(left.R_BC[:, 0], [0, -1, 0], atol=1e-12)
    np.testing.assert_allclose(right.R_BC, left.R_BC, atol=1e-12)
    np.testing.assert_allclose(right.p_BC - left.p_BC, [0.0, -0.11, 0.0], atol=1e-12)
    assert left.p_BC[0] == pytest.approx(0.1)


def small_vehicle_diagram(text):
    from tests.closed_loop import open_loop_vehicle
    scenario = scenario_from_text(text)
    vehicle, simulator = open_loop_vehicle(scenario, control=(9.81, 0.0, 0.0, 0.0))
    vehicle.scenario = scenario
    return vehicle, simulator


def port_value(vehicle, simulator, name):
    return vehicle.GetOutputPort(name).Eval(vehicle.GetMyContextFromRoot(
        simulator.get_context()))


@pytest.mark.parametrize("delay", [0.0, 0.02])
def test_frames_come_at_the_camera_rate_with_their_capture_time(delay):
    """A sampled camera holds each frame for 1/fps and says when it was captured; with an
    output_delay (asynchronous) the frame appears that much after its capture."""
    vehicle, simulator = small_vehicle_diagram(
        "sensors: {stereo: {enabled: false}, imu: {enabled: false}, "
        f"down_camera: {{output_delay: {delay}}}}}\n")
    simulator.Initialize()
    assert port_value(vehicle, simulator, "down_image_time")[0] == -1.0   # no frame yet
    assert port_value(vehicle, simulator, "down_image").width() == 0
    period = 1.0 / 30.0
    for t in (0.05, 0.07, 0.125, 0.16):
        simulator.AdvanceTo(t)
        expected = math.floor((t - delay) / period + 1e-9) * period
        assert port_value(vehicle, simulator, "down_image_time")[0] == pytest.approx(expected)
        image = port_value(vehicle, simulator, "down_image")
        assert (image.width(), image.height()) == (640, 480)
    # The vehicle rests on the ground: the held frame is what the camera sees from there.
    sensor = vehicle.GetSubsystemByName("down_camera")
    if delay == 0.0:
        fresh = sensor.color_image_output_port().Eval(
            sensor.GetMyContextFromRoot(simulator.get_context())).data
    else:
        scenario = vehicle.scenario
        scenario.sensors.down_camera.output_delay = 0.0
        X_WB = vehicle.plant.EvalBodyPoseInWorld(
            vehicle.plant.GetMyContextFromRoot(simulator.get_context()), vehicle.body)
        fresh = RenderRig(scenario.vehicle, scenario.world, scenario.pad, scenario.sensors).render("down", X_WB)
    held = image.data.astype(int)
    assert np.abs(held - fresh.astype(int)).mean() < 1.0
    assert held[..., :3].std() > 20       # the textured ground, not a blank frame


@pytest.mark.slow      # by CPU time: make test-fast leaves it out
def test_async_down_camera_beside_the_synchronous_stereo_pair_sees_the_world():
    """The one allowed async camera next to the synchronous stereo renderer: VTK's EGL warns
    on every frame (see bench/cameras.py), but the frame is the one a fresh render gives."""
    vehicle, simulator = small_vehicle_diagram(
        "sensors: {imu: {enabled: false}, down_camera: {output_delay: 0.02}}\n")
    simulator.Initialize()
    simulator.AdvanceTo(0.3)
    held = port_value(vehicle, simulator, "down_image").data.astype(int)
    assert port_value(vehicle, simulator, "stereo_left_image").width() > 0   # rendered too
    scenario = vehicle.scenario
    scenario.sensors.down_camera.output_delay = 0.0
    X_WB = vehicle.plant.EvalBodyPoseInWorld(
        vehicle.plant.GetMyContextFromRoot(simulator.get_context()), vehicle.body)
    fresh = RenderRig(scenario.vehicle, scenario.world, scenario.pad, scenario.sensors).render("down", X_WB)
    assert np.abs(held - fresh.astype(int)).mean() < 1.0
    assert held[..., :3].std() > 20


def test_disabled_sensors_have_no_ports():
    vehicle, _ = small_vehicle_diagram(
        "sensors: {down_camera_enabled: false, stereo: {enabled: false}, imu: {enabled: false}}\n")
    for name in ("down_image", "stereo_left_image", "stereo_right_image", "imu",
                 "down_image_time"):
        assert not vehicle.HasOutputPort(name)
    assert vehicle.camera_models == {}


def test_bad_camera_settings_are_scenario_errors():
    with pytest.raises(ScenarioError, match="depth"):
        small_vehicle_diagram("sensors: {down_camera: {depth: true}}\n")
    with pytest.raises(ScenarioError, match="only one camera"):
        small_vehicle_diagram("sensors: {render_engine: vtk, down_camera: {output_delay: 0.01}, "
                              "stereo: {camera: {output_delay: 0.01}}}\n")


@pytest.mark.slow      # by CPU time: make test-fast leaves it out
def test_with_gl_every_camera_may_render_asynchronously():
    """RenderEngineGl allows an RgbdSensorAsync per camera (VTK's EGL does not): each held
    frame is what a fresh synchronous render sees and its time is the capture time."""
    from vioquad_drake.vehicle.render_engine import find_display
    if find_display() is None:
        pytest.skip("no X display can be had here: VTK only")
    vehicle, simulator = small_vehicle_diagram(
        "sensors: {render_engine: gl, imu: {enabled: false}, down_camera: {output_delay: 0.02},"
        " stereo: {camera: {output_delay: 0.02}}}\n")
    simulator.Initialize()
    simulator.AdvanceTo(0.3)
    scenario = vehicle.scenario
    scenario.sensors.down_camera.output_delay = 0.0
    scenario.sensors.stereo.camera.output_delay = 0.0
    X_WB = vehicle.plant.EvalBodyPoseInWorld(
        vehicle.plant.GetMyContextFromRoot(simulator.get_context()), vehicle.body)
    rig = RenderRig(scenario.vehicle, scenario.world, scenario.pad, scenario.sensors)
    fps = {"down": scenario.sensors.down_camera.fps, "stereo_left": scenario.sensors.stereo.camera.fps,
           "stereo_right": scenario.sensors.stereo.camera.fps}
    for camera in ("down", "stereo_left", "stereo_right"):
        # the last capture at k / fps whose output (0.02 s later) is before 0.3 s
        last = math.floor((0.3 - 0.02) * fps[camera]) / fps[camera]
        assert port_value(vehicle, simulator, f"{camera}_image_time")[0] == pytest.approx(last)
        held = port_value(vehicle, simulator, f"{camera}_image").data.astype(int)
        assert np.abs(held - rig.render(camera, X_WB).astype(int)).mean() < 1.0
        assert held[..., :3].std() > 20


def test_right_camera_is_the_left_moved_along_its_x():
    left = Scenario().sensors.stereo.camera
    left.X_BC = type(left.X_BC)(RigidTransform(RotationMatrix.MakeZRotation(0.1), [0, 0, 0.01]))
    right = right_camera_config(left, 0.2)
    X_BC_l = CameraModel.from_camera_config(left).X_BC
    X_BC_r = CameraModel.from_camera_config(right).X_BC
    np.testing.assert_allclose((X_BC_l.inverse() @ X_BC_r).translation(), [0.2, 0, 0], atol=1e-12)
    np.testing.assert_allclose((X_BC_l.inverse() @ X_BC_r).rotation().matrix(), np.eye(3),
                               atol=1e-12)
