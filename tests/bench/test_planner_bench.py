"""The planner bench's witness that a start cannot be certified, against the pinhole geometry:
a pad right below the camera keeps its claim; a pad a few pixels inside the image's edge loses
it to a rotation of the attitude margin (which moves it by about fx * margin / cos^2 of its
angle, tens of pixels) but keeps it without one, and loses it once outside the image. And no
start the image certificate accepts is one the witness says it cannot be."""

import dataclasses

import numpy as np

from vioquad_drake.bench.planner import PAD, claim_witness, grid_starts
from vioquad_drake.config.planner_config import camera_half_angles, flight_envelope
from vioquad_drake.config.scenario import Scenario
from vioquad_drake.core.camera_model import CameraModel
from vioquad_drake.planning.landing_planner import plan_landing


def camera():
    return CameraModel.from_camera_config(Scenario().sensors.down_camera)


def start_seeing_pad_at(cam, u_px, h=1.5):
    """A level start at yaw 0, h above the pad, from which the pad centre is seen at pixel
    (u_px, cy): at a fixed height the pixel is affine in the body's horizontal offset."""
    def uv(d):
        return cam.project_many(PAD, PAD + [d[0], d[1], h], np.eye(3))[0]
    base = uv([0.0, 0.0])
    J = np.column_stack([uv([0.1, 0.0]) - base, uv([0.0, 0.1]) - base]) / 0.1
    d = np.linalg.solve(J, np.array([u_px, cam.intrinsics.cy]) - base)
    r0 = PAD + [d[0], d[1], h]
    assert np.allclose(uv(d), [u_px, cam.intrinsics.cy], atol=1e-9)
    return r0


def test_the_witness_follows_the_pinhole_geometry():
    cam = camera()
    w = cam.intrinsics.width
    centre = start_seeing_pad_at(cam, cam.intrinsics.cx)
    assert not claim_witness(cam, centre, 0.0, PAD, 0.05, 0.03, 0.015)
    edge = start_seeing_pad_at(cam, w - 0.5 - 5.0)          # 5 px inside the right edge
    assert claim_witness(cam, edge, 0.0, PAD, 0.05, 0.0, 0.0)
    assert not claim_witness(cam, edge, 0.0, PAD, 0.0, 0.0, 0.0)
    outside = start_seeing_pad_at(cam, w - 0.5 + 1.0)       # 1 px outside
    assert claim_witness(cam, outside, 0.0, PAD, 0.0, 0.0, 0.0)


def test_no_accepted_image_plan_starts_where_the_witness_says_it_cannot():
    scenario = Scenario()
    cam = camera()
    cfg = dataclasses.replace(scenario.planner, fov_method="certified_image")
    env = flight_envelope(scenario.controller.pampc, 18.67)
    accepted = witnessed = 0
    for r0, v0, yaw0, pad_yaw in grid_starts(25, 15, camera_half_angles(cam.intrinsics)):
        failed = claim_witness(cam, r0, yaw0, PAD, cfg.fov_margin, cfg.fov_position_margin,
                               cfg.fov_keep_radius)
        witnessed += failed
        p = plan_landing(0.0, r0, v0, np.zeros(3), yaw0, PAD, pad_yaw, np.zeros(3), cfg, cam,
                         0.1, envelope=env, heading_symmetry=1)
        accepted += p.success
        assert not (p.success and failed), (r0, p.message)
    assert accepted >= 10 and witnessed >= 5      # both kinds of start are in the sample
