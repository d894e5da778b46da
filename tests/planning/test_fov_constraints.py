"""FOV constraints: the guaranteed method keeps the pad centre in the down image along the
whole plan where the unconstrained plan loses it; the thesis's (4.15)-(4.16) side by side;
infeasible starts come back flagged, never as an exception.

"In the image" is checked here from scratch: the reference's attitude (flatness) at 200 Hz, the
scenario's camera mount, and the camera model's projection and in-image test."""

import dataclasses

import numpy as np

from vioquad_drake.config.planner_config import planner_half_angles
import pytest

from vioquad_drake.config.scenario import Scenario
from vioquad_drake.core.camera_model import CameraModel, down_camera_mount
from vioquad_drake.core.rotations import quat_to_rotation
from vioquad_drake.planning.fov_constraints import check_plan, thesis_angles
from vioquad_drake.planning.landing_planner import plan_landing

PAD = np.array([4.0, 4.0, 0.0])
PAD_YAW = 1.2
REST_HEIGHT = 0.1
METHODS = ("none", "thesis", "sampled")

# Moving away from the pad at 1 m/s (as when a search line passes it), offsets on both axes.
STARTS = {
    "A: -0.3,-0.3 m, away along -x": (PAD + [-0.3, -0.3, 1.5], [-1.0, 0.0, 0.0], 0.0, [0, 0, 0]),
    "B: -0.3,-0.3 m, away diagonally": (PAD + [-0.3, -0.3, 1.5], [-0.7071, -0.7071, 0.0], 0.0,
                                        [0, 0, 0]),
    "C: +0.3,-0.2 m, away along +x": (PAD + [0.3, -0.2, 1.5], [1.0, 0.0, 0.0], 0.0, [0, 0, 0]),
    "D: -0.3,+0.2 m, away along -x, braking": (PAD + [-0.3, 0.2, 1.5], [-1.0, 0.0, 0.0], 0.0,
                                               [0.5, 0.0, 0.0]),
    "E: +0.25,+0.25 m, away along +y, yaw 0.6": (PAD + [0.25, 0.25, 1.5], [0.0, 1.0, 0.0], 0.6,
                                                 [0, 0, 0]),
}


def config_for(scenario, method):
    return dataclasses.replace(scenario.planner, fov=method != "none",
                               fov_method="sampled" if method == "none" else method)


def pixels_outside(plan, camera, rate_hz=200.0):
    """Largest distance (px) of the pad centre outside the image along the plan, recomputed."""
    ref = plan.reference
    t = np.linspace(ref.t0, ref.t_end, int(ref.duration * rate_hz) + 1)
    x, _ = ref.sample_many(t)
    uv, depth = camera.project_many(PAD, x[:, 0:3], quat_to_rotation(x[:, 6:10]))
    assert np.all(depth > 0)
    w, h = camera.intrinsics.width, camera.intrinsics.height
    outside = np.maximum.reduce([-0.5 - uv[:, 0], uv[:, 0] - (w - 0.5), -0.5 - uv[:, 1],
                                 uv[:, 1] - (h - 0.5), np.zeros(len(t))])
    return float(outside.max()), camera.in_image(uv, depth)


@pytest.fixture(scope="module")
def results(scenario, camera):
    out = {}
    for name, (r0, v0, yaw0, a0) in STARTS.items():
        for method in METHODS:
            out[name, method] = plan_landing(0.0, r0, v0, a0, yaw0, PAD, PAD_YAW, np.zeros(3),
                                             config_for(scenario, method), camera, REST_HEIGHT)
    lines = ["", f"{'start':44s}" + "".join(f"{m:>22s}" for m in METHODS)]
    for name in STARTS:
        cells = []
        for m in METHODS:
            p = out[name, m]
            cells.append(f"{p.max_fov_violation_px:8.1f} px {p.total_ms:6.1f} ms" if p.success
                         else f"{'no plan':>22s}")
        lines.append(f"{name:44s}" + "".join(f"{c:>22s}" for c in cells))
    print("\nLargest pad-centre excursion outside the image along the plan:" + "\n".join(lines))
    return out


@pytest.mark.parametrize("name", list(STARTS))
def test_guaranteed_keeps_the_pad_in_view_where_unconstrained_loses_it(results, camera, name):
    free, guaranteed = results[name, "none"], results[name, "sampled"]
    assert free.success
    assert pixels_outside(free, camera)[0] > 0.0, "the unconstrained plan keeps the pad: not a test"
    assert guaranteed.success and guaranteed.feasible, guaranteed.message
    worst, inside = pixels_outside(guaranteed, camera)
    assert worst == 0.0 and np.all(inside)


@pytest.mark.parametrize("method", METHODS)
def test_reported_violation_matches_the_projection(results, camera, method):
    for name in STARTS:
        p = results[name, method]
        assert p.success and p.method == method
        assert p.max_fov_violation_px == pytest.approx(pixels_outside(p, camera)[0], abs=1.0)


def test_thesis_constraints_as_printed_do_not_bind_moving_away(results):
    """The measured weakness: (4.15)-(4.16) only bound the tilt, so on these starts the
    thesis plan is the unconstrained one and loses the pad just as it does."""
    for name in STARTS:
        free, thesis = results[name, "none"], results[name, "thesis"]
        t = np.linspace(0.0, free.duration, 101)
        np.testing.assert_allclose(thesis.reference.position_many(t),
                                   free.reference.position_many(t), atol=1e-9)
        assert thesis.max_fov_violation_px == pytest.approx(free.max_fov_violation_px)


def test_thesis_constraints_hold_at_the_knots_when_active(scenario, camera):
    """A start near the edge of the view, moving out, with 3 s to land: the knot constraints
    bind and the plan meets them, with theta linear from theta(t0) to theta(tm). (Between the
    knots nothing holds it: this plan loses the pad by far, which the planner reports.)"""
    cfg = config_for(scenario, "thesis")
    r0, v0 = PAD + [-0.9, 0.0, 1.5], [-1.0, 0.0, 0.0]
    p = plan_landing(0.0, r0, v0, np.zeros(3), 0.0, PAD, 0.0, np.zeros(3), cfg,
                     camera, REST_HEIGHT, duration=3.0)
    assert p.success and "active" in p.message and p.solves == 1, p.message
    ref, m = p.reference, cfg.segments
    knots = ref.position.get_segment_times()[1:-1]
    acc = ref.position.derivative(2).vector_values(knots).T
    theta0 = thesis_angles(r0 + camera.p_BC, PAD)       # level start: camera below the body
    theta = theta0[None, :] * (1 - np.arange(1, m) / m)[:, None]
    bound = np.tan(np.array(planner_half_angles(cfg, camera.intrinsics)) - np.abs(theta)) * (acc[:, 2:3] + 9.81)
    assert np.all(np.abs(acc[:, :2]) <= bound * (1 + 1e-3) + 1e-4)
    assert p.max_fov_violation_px == pytest.approx(pixels_outside(p, camera)[0], rel=1e-3)
    free = plan_landing(0.0, r0, v0, np.zeros(3), 0.0, PAD, 0.0, np.zeros(3),
                        config_for(scenario, "none"), camera, REST_HEIGHT, duration=3.0)
    acc_free = free.reference.position.derivative(2).vector_values(knots).T
    assert np.any(np.abs(acc_free[:, :2]) > bound * 1.01)


def test_thesis_camera_mount(scenario):
    """The thesis's camera 0.108 m forward of the body: the plan still lands the body on the
    pad, keeps the pad in view, and the offset camera is what the constraints reason about."""
    sc = Scenario()
    cam = CameraModel(CameraModel.from_camera_config(sc.sensors.down_camera).intrinsics,
                      down_camera_mount((0.108, 0.0, 0.0)))
    r0, v0 = STARTS["C: +0.3,-0.2 m, away along +x"][:2]
    p = plan_landing(0.0, r0, v0, np.zeros(3), 0.0, PAD, PAD_YAW, np.zeros(3),
                     config_for(sc, "sampled"), cam, REST_HEIGHT)
    assert p.success, p.message
    assert pixels_outside(p, cam)[0] == 0.0
    np.testing.assert_allclose(p.reference.position_many([p.reference.t_end])[0][:2], PAD[:2],
                               atol=1e-9)


@pytest.mark.parametrize("method", ["sampled", "thesis"])
def test_infeasible_starts_are_flagged_without_exceptions(scenario, camera, method):
    cfg = config_for(scenario, method)
    cases = {
        # (4.8)-(4.9): the pad already outside alpha, moving further out.
        "pad beyond alpha": (PAD + [1.6, 0.9, 1.5], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]),
        "camera below the pad": (PAD + [0.0, 0.0, -0.2], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]),
        "not finite": (PAD + [np.nan, 0.0, 1.5], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]),
        "free fall": (PAD + [0.0, 0.0, 1.5], [0.0, 0.0, 0.0], [0.0, 0.0, -9.81]),
    }
    for label, (r0, v0, a0) in cases.items():
        p = plan_landing(0.0, r0, v0, a0, 0.0, PAD, PAD_YAW, np.zeros(3), cfg, camera,
                         REST_HEIGHT)
        assert not p.success and not p.feasible and p.reference is None, label
        assert p.message, label
    p = plan_landing(0.0, PAD + [1.6, 0.9, 1.5], [1, 0, 0], np.zeros(3), 0.0, PAD, PAD_YAW,
                     np.zeros(3), cfg, camera, REST_HEIGHT)
    assert "infeasible" in p.message


def test_check_plan_geometry(camera):
    """The exact check against hand-made poses: pad straight below -> principal point; tilted
    so that the pad sits at alpha on an image axis -> zero excess."""
    alpha_x, alpha_y = 0.5925, 0.70
    R_level = np.eye(3)[None]
    body = np.array([[4.0, 4.0, 1.55]])        # camera 0.05 m below: 1.5 m above the pad
    c = check_plan(camera, [0.0], PAD[None], body, R_level, alpha_x, alpha_y)
    np.testing.assert_allclose(c.uv[0], [319.5, 239.5], atol=1e-9)
    assert c.border_px[0] == 0.0 and c.box_excess[0] == pytest.approx(-alpha_x)
    # Pad forward of the body by 1.5 tan(alpha_x): image up (body x), on the alpha_x edge.
    pad = PAD + [1.5 * np.tan(alpha_x), 0.0, 0.0]
    c = check_plan(camera, [0.0], pad[None], body, R_level, alpha_x, alpha_y)
    assert c.box_excess[0] == pytest.approx(0.0, abs=1e-12)
    assert c.uv[0, 1] < 239.5                  # image up
    # Far outside the image: the border distance in pixels.
    pad = PAD + [0.0, 3.0, 0.0]
    c = check_plan(camera, [0.0], pad[None], body, R_level, alpha_x, alpha_y)
    expected = (camera.intrinsics.cx - camera.intrinsics.fx * 3.0 / 1.5) - (-0.5)
    assert c.border_px[0] == pytest.approx(-expected)
