"""SITL over MAVLink: `vioquad fly diagrams/sitl_landing.yaml` in lockstep with
tools/fake_px4.py in its own process, and the render-only world that makes SITL's camera images
from the peer's ground truth."""

import json

import cv2
import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.framework import DiagramBuilder

from vioquad_drake.paths import DIAGRAMS_DIR
from vioquad_drake.scenario import load_scenario
from vioquad_drake.state_conversion import yaw_to_quat

# The scripted mission to the pad's known pose with the geometric controller, on PX4's
# estimate, no cameras: the full search-and-land of sitl_landing.yaml takes ~30 s simulated
# with rendering and PAMPC, minutes of wall time on this machine (see docs/HARDWARE.md).
SHORT_SITL = ["vehicle.mavlink.url=udpin:127.0.0.1:0", "vehicle.initial_position=[3.3, 3.6]",
              "mission.kind=scripted", "mission.land_on=pad", "controller.kind=geometric",
              "mission.takeoff_height=1.0", "mission.hover_time=0.5", "duration=20.0",
              "sensors.down_camera_enabled=false", "sensors.stereo.enabled=false"]


@pytest.mark.slow
@pytest.mark.timeout(150)
def test_lockstep_sitl_landing_ends_on_the_pad(tmp_path):
    """The scripted mission on PX4's estimate lands on the pad's known pose; the error is from
    the peer's HIL_STATE_QUATERNION (1e-7 deg: about 1 cm resolution)."""
    from vioquad_drake.commands.fly import fly
    scenario = load_scenario(DIAGRAMS_DIR / "sitl_landing.yaml", SHORT_SITL)
    summary, report = fly(scenario, tmp_path, spawn_peer=True, progress=False)
    assert report["lockstep"] and report["truth"] == "HIL_STATE_QUATERNION"
    assert summary["landed"]
    assert summary["landing_error_m"] <= 0.10
    assert summary["touchdown_speed_mps"] <= 0.5
    peer_log = (tmp_path / "peer.log").read_text()
    assert "running free" not in peer_log                   # every step waited for the diagram
    assert "disarmed (commanded)" in peer_log
    modes = [m for _, m in summary["modes"]]
    assert modes[-1] == "landed"
    # The truth (HIL_STATE_QUATERNION) and PX4's estimate (LOCAL_POSITION_NED + the origin)
    # describe the same flight: the peer's estimate is its truth.
    log = np.load(tmp_path / "log.npz")
    t_est, est = log["state_estimate_t"], log["state_estimate"]
    t_true, truth = log["true_state_t"], log["true_state"]
    airborne = (t_true > 2.0) & (t_true < t_true[-1] - 3.0)
    for i in range(3):
        gap = np.abs(np.interp(t_true[airborne], t_est, est[:, i]) - truth[airborne, i])
        assert np.percentile(gap, 95) < 0.03, (i, gap.max())
    assert json.loads((tmp_path / "fly.json").read_text())["link_lost_at"] is None


def test_render_world_is_posed_from_the_state_with_the_down_camera_mount():
    """Moving the vehicle 0.3 m over the flat ground shifts the down image by what the camera
    model projects: the render-only world (posed from HIL truth in SITL) sees what it should."""
    from vioquad_drake.hardware_vehicle import _sensor_factory
    from vioquad_drake.render_world import RenderWorld
    scenario = load_scenario(DIAGRAMS_DIR / "sitl_landing.yaml", ["sensors.stereo.enabled=false"])
    builder = DiagramBuilder()
    world = builder.AddSystem(RenderWorld(scenario, add_sensors=_sensor_factory()))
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
