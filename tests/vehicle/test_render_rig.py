"""RenderRig renders on demand even where the scenario's cameras are asynchronous: the frame
at a pose is the synchronous camera's at that pose (an async sensor would only hold its last
frame)."""

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw

from vioquad_drake.config.scenario import Scenario
from vioquad_drake.vehicle.render_rig import RenderRig


def test_async_cameras_in_the_scenario_render_fresh_frames_at_each_pose():
    scenario = Scenario()
    scenario.sensors.imu.enabled = False
    scenario.sensors.stereo.enabled = False
    scenario.sensors.down_camera.output_delay = 0.02
    rig = RenderRig(scenario.vehicle, scenario.world, scenario.pad, scenario.sensors)
    assert scenario.sensors.down_camera.output_delay == 0.02      # the caller's left alone
    scenario.sensors.down_camera.output_delay = 0.0
    sync = RenderRig(scenario.vehicle, scenario.world, scenario.pad, scenario.sensors)
    a = RigidTransform(RollPitchYaw(0.0, 0.0, 0.3), [4.0, 4.0, 1.05])
    b = RigidTransform(RollPitchYaw(0.0, 0.0, -0.5), [1.0, 2.0, 1.5])
    for X_WB in (a, b):
        np.testing.assert_array_equal(rig.render("down", X_WB), sync.render("down", X_WB))
    assert np.abs(rig.render("down", a).astype(int) - rig.render("down", b).astype(int)).mean() > 5
