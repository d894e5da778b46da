"""The down camera's frustum: its rays end at the image corners and ride on the vehicle in
Meshcat."""

import numpy as np
from pydrake.geometry import Meshcat, MeshcatParams
from pydrake.systems.analysis import Simulator

from vioquad_drake.config.scenario import Scenario, scenario_from_text
from vioquad_drake.core.camera_model import CameraModel
from vioquad_drake.outputs.camera_frustum import frustum_segments
from vioquad_drake.stack.build import build_diagram


def test_frustum_rays_end_at_the_image_corners_and_ride_on_the_body():
    camera = CameraModel.from_camera_config(Scenario().sensors.down_camera)
    start, end = frustum_segments(camera, depth=1.0)
    uv, depth = camera.project_many(end[:, 0:4].T, np.zeros(3), np.eye(3))
    np.testing.assert_allclose(uv, [[-0.5, -0.5], [639.5, -0.5], [639.5, 479.5], [-0.5, 479.5]],
                               atol=1e-9)
    np.testing.assert_allclose(depth, 1.0)
    np.testing.assert_allclose(start[:, 0], camera.p_BC)
    meshcat = Meshcat(MeshcatParams(host="127.0.0.1"))
    scenario = scenario_from_text("duration: 0.05\nsensors: {down_camera_enabled: false, "
                                  "stereo: {enabled: false}, imu: {enabled: false}}\n"
                                  "controller: {kind: geometric}\nestimator: {kind: ground_truth}\n"
                                  "mission: {kind: scripted}\n")
    simulator = Simulator(build_diagram(scenario, meshcat=meshcat).diagram)
    simulator.AdvanceTo(0.05)   # the visualizer clears its tree at initialisation, then draws
    assert meshcat.HasPath("/drake/visual/quadrotor/base_link/down_camera_frustum")
