"""The render-only world that makes SITL's camera images from the peer's ground truth: posed
from a state, it sees what the camera model says it should."""

import cv2
import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.framework import DiagramBuilder

from vioquad_drake.config.scenario import load_scenario
from vioquad_drake.core.paths import DIAGRAMS_DIR
from vioquad_drake.core.rotations import yaw_to_quat


def test_render_world_is_posed_from_the_state_with_the_down_camera_mount():
    """Moving the vehicle 0.3 m over the flat ground shifts the down image by what the camera
    model projects: the render-only world (posed from HIL truth in SITL) sees what it should."""
    from vioquad_drake.vehicle.render_world import RenderWorld
    scenario = load_scenario(DIAGRAMS_DIR / "sitl_landing.yaml", ["sensors.stereo.enabled=false"])
    builder = DiagramBuilder()
    world = builder.AddSystem(RenderWorld(scenario.vehicle, scenario.world, scenario.pad,
                                          sensors=scenario.sensors))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    camera = world.GetSubsystemByName("down_camera")
    model = world.camera_models["down"]
    yaw = 0.4
    images, poses = [], []
    for p in ([3.0, 1.5, 1.5], [3.3, 1.5, 1.5]):            # over the textured ground
        x = np.zeros(13)
        x[0:3], x[6:10] = p, yaw_to_quat(yaw)
        world.GetInputPort("state").FixValue(world.GetMyContextFromRoot(context), x)
        rgba = camera.color_image_output_port().Eval(camera.GetMyContextFromRoot(context))
        images.append(cv2.cvtColor(np.array(rgba.data)[:, :, :3], cv2.COLOR_RGB2GRAY)
                      .astype(np.float32))
        poses.append(RigidTransform(RollPitchYaw(0, 0, yaw), p))
    (du, dv), response = cv2.phaseCorrelate(images[0], images[1])
    ground_point = np.array([3.0, 1.5, 0.0])
    (u0, v0, _), (u1, v1, _) = (model.project(ground_point, X) for X in poses)
    assert response > 0.3
    # phaseCorrelate gives the shift that maps the first image onto the second.
    np.testing.assert_allclose([du, dv], [u1 - u0, v1 - v0], atol=0.5)
    assert np.hypot(du, dv) > 50.0                            # 0.3 m at 1.45 m: ~66 px


def test_measurement_level_down_camera_in_sitl_sees_the_tags_where_they_project():
    """sensors.model measurement in SITL: the tag corners come from the state the render world
    is posed from (the peer's truth), at the pixels the camera model projects the pad's tag
    corners to; nothing is rendered."""
    from pydrake.systems.analysis import Simulator

    from vioquad_drake.vehicle.measurement_sensors import SURFACE_OFFSET_M
    from vioquad_drake.vehicle.render_world import RenderWorld
    from vioquad_drake.vehicle.world import pad_pose
    scenario = load_scenario(DIAGRAMS_DIR / "sitl_landing.yaml", [
        "sensors.stereo.enabled=false", "sensors.model=measurement",
        "sensors.measurement.tag_corner_std=0.0", "sensors.measurement.tag_min_cell_px=0.1",
        "sensors.measurement.tag_softness_px=0.01"])   # every tag in view is decoded
    builder = DiagramBuilder()
    world = builder.AddSystem(RenderWorld(scenario.vehicle, scenario.world, scenario.pad,
                                          sensors=scenario.sensors))
    diagram = builder.Build()
    assert world.render_engine is None and not world.HasOutputPort("down_image")
    X_WA = pad_pose(scenario.pad)
    p, yaw = X_WA.translation() + [0.2, -0.1, 0.7], 0.4
    x = np.zeros(13)
    x[0:3], x[6:10] = p, yaw_to_quat(yaw)
    simulator = Simulator(diagram)
    world.GetInputPort("state").FixValue(world.GetMyContextFromRoot(simulator.get_context()), x)
    simulator.AdvanceTo(0.1)
    corners = world.GetOutputPort("down_tag_corners").Eval(
        world.GetMyContextFromRoot(simulator.get_context()))
    model = world.camera_models["down"]
    X_WB = RigidTransform(RollPitchYaw(0, 0, yaw), p)
    layout = world.world.layout
    expected = {}
    for tag in layout.tags:
        projected = np.array([model.project(X_WA.multiply(c + [0.0, 0.0, SURFACE_OFFSET_M]),
                                            X_WB) for c in tag.corners_A])
        if np.all(model.in_image(projected[:, :2], projected[:, 2])):
            expected[tag.id] = projected[:, :2]
    assert 5 <= len(expected) < len(layout.tags)              # some tags off the image
    assert sorted(i for i, _ in corners.tags) == sorted(expected)
    for tag_id, uv in corners.tags:
        np.testing.assert_allclose(uv, expected[tag_id], atol=1e-6)
