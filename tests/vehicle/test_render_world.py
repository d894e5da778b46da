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
