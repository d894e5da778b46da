"""LandingPadEstimator in diagrams with the rendered world: (4.7) against ground truth, the
capture-time pose, gating, occlusions, and the Kalman filter on a moving pad."""

import math

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.sensors import ImageRgba8U

from vioquad_drake.config.scenario import OcclusionInterval
from vioquad_drake.estimation.pad.landing_pad_estimator import LandingPadEstimator
from vioquad_drake.vehicle.pose_renderer import PoseRenderer, body_state

from tests.pad_scenes import (camera_over_pad, estimator_diagram, hover_state, make_scenario,
                              yaw_error)


def within_range_tolerance(p_est, p_true, p_camera):
    rng = np.linalg.norm(np.asarray(p_true) - np.asarray(p_camera))
    return np.linalg.norm(np.asarray(p_est) - np.asarray(p_true)) < 0.01 * rng + 0.01


def test_world_pose_by_4_7_from_a_tilted_yawed_vehicle():
    """Hovering with roll 15 deg, pitch -10 deg, yaw 2 rad, pad off-centre: X_WA = X_WB X_BC X_CA
    matches the world's pad; pad_relative and pad_pixel match the true geometry; every frame is
    processed once; no detections inside a tag-occlusion interval."""
    scenario = make_scenario()
    scenario.faults.tag_occlusions = [OcclusionInterval(start=0.3, end=0.5)]
    probe = PoseRenderer(scenario.vehicle, scenario.world, scenario.pad, scenario.sensors)
    X_WA, camera = probe.X_WA, probe.camera_model
    X_WB = RigidTransform(RollPitchYaw(math.radians(15.0), math.radians(-10.0), 2.0),
                          X_WA.translation() + [0.4, 0.4, 1.3])
    diagram, world, (est,) = estimator_diagram(scenario, hover_state(X_WB), hover_state(X_WB),
                                               [None])
    simulator = Simulator(diagram)
    context = est.GetMyContextFromRoot(simulator.get_mutable_context())
    simulator.AdvanceTo(0.25)
    pad = est.GetOutputPort("pad_estimate").Eval(context)
    X_WC = camera.X_WC(X_WB)
    assert pad.valid and pad.visible
    assert within_range_tolerance(pad.X_WA.translation(), X_WA.translation(), X_WC.translation())
    assert abs(math.degrees(yaw_error(pad.X_WA.rotation(), X_WA.rotation()))) < 1.0
    assert np.all(np.isfinite(pad.covariance))
    assert np.all(np.linalg.eigvalsh(pad.covariance) > 0.0)
    relative = est.GetOutputPort("pad_relative").Eval(context)
    X_CA = X_WC.inverse() @ X_WA
    assert relative.visible
    assert within_range_tolerance(relative.X_CA.translation(), X_CA.translation(), np.zeros(3))
    u, v, depth = camera.project(X_WA.translation(), X_WB)
    pixel = est.GetOutputPort("pad_pixel").Eval(context)
    assert pixel[2] == 1.0 and math.hypot(pixel[0] - u, pixel[1] - v) < 1.0
    assert math.hypot(u - camera.intrinsics.cx, v - camera.intrinsics.cy) > 80.0   # off-centre
    # Each 30 Hz frame once: frames captured at 0, 1/30, ... up to the newest processed one.
    tracker = est.estimator_state(context).tracker
    assert tracker.frames == round(tracker.last_frame_time * 30.0) + 1 == tracker.fits

    simulator.AdvanceTo(0.45)
    pad = est.GetOutputPort("pad_estimate").Eval(context)
    assert pad.valid and not pad.visible and pad.t_last < 0.3
    assert est.GetOutputPort("pad_pixel").Eval(context)[2] == 0.0
    assert not est.GetOutputPort("pad_relative").Eval(context).visible
    simulator.AdvanceTo(0.6)
    pad = est.GetOutputPort("pad_estimate").Eval(context)
    assert pad.visible and pad.t_last > 0.5


def test_world_pose_uses_the_body_pose_at_capture_time():
    """A vehicle crossing the pad at 2 m/s while yawing at 1 rad/s, frames processed 13-30 ms
    after capture: each world measurement matches the pad (the pose at the output time
    would miss it by several centimetres)."""
    scenario = make_scenario(filter="none", update_period=0.05)
    # captures at 0.02 + k / 30, processed at 0.05 j: every frame waits 13 or 30 ms
    scenario.sensors.down_camera.capture_offset = 0.02
    probe = PoseRenderer(scenario.vehicle, scenario.world, scenario.pad, scenario.sensors)
    X_WA, camera = probe.X_WA, probe.camera_model

    def X_WB(t):
        return RigidTransform(RollPitchYaw(0.1, -0.05, 0.5 + 1.0 * t),
                              X_WA.translation() + [-0.7 + 2.0 * t, 0.15, 1.4])

    f = lambda t: body_state(X_WB(t), v_W=(2.0, 0.0, 0.0), omega_B=(0.0, 0.0, 1.0))  # noqa: E731
    diagram, world, (est,) = estimator_diagram(scenario, f, f, [None])
    simulator = Simulator(diagram)
    root = simulator.get_mutable_context()
    context = est.GetMyContextFromRoot(root)
    checked, late, naive_errors = 0, 0, []
    for k in range(1, 15):
        simulator.AdvanceTo(0.05 * k + 1e-4)
        result = est.estimator_state(context).last_result
        if result is None or result.X_WA is None or result.capture_time < 0.05 * (k - 1):
            continue
        tc = result.capture_time
        p_camera = camera.X_WC(X_WB(tc)).translation()
        assert within_range_tolerance(result.X_WA.translation(), X_WA.translation(), p_camera)
        assert abs(math.degrees(yaw_error(result.X_WA.rotation(), X_WA.rotation()))) < 1.0
        processed_at = 0.05 * k
        late += processed_at - tc > 0.015
        naive = camera.X_WC(X_WB(processed_at)) @ result.fit.X_CA
        naive_errors.append(np.linalg.norm(naive.translation() - X_WA.translation()))
        checked += 1
    assert checked >= 10 and late >= checked // 2        # half of them 30 ms
    assert max(naive_errors) > 0.05


@pytest.mark.slow      # by CPU time (> 4 s): make test-fast leaves it out
def test_kalman_follows_a_pad_moving_at_half_a_metre_per_second():
    """The pad moves at 0.5 m/s under a hovering vehicle (rendered as the same relative motion
    over the world's still pad): after 2 s the Kalman filter's position error is < 5 cm and its
    velocity is the pad's; the thesis's smoothing, on the same frames, lags far behind."""
    scenario = make_scenario()
    probe = PoseRenderer(scenario.vehicle, scenario.world, scenario.pad, scenario.sensors)
    X_WA_render = probe.X_WA
    # The virtual world V: the vehicle hovers, the pad moves.
    X_VB = RigidTransform(RollPitchYaw(0.0, 0.0, 0.3), [0.0, 0.0, 1.5])
    v_pad = 0.5 * np.array([math.cos(0.4), math.sin(0.4), 0.0])
    p0 = np.array([-0.55, -0.2, 0.0])

    def X_VA(t):
        return RigidTransform(RotationMatrix.MakeZRotation(1.2), p0 + v_pad * t)

    def render_state(t):      # the same camera-from-pad pose over the still, rendered pad
        return body_state(X_WA_render @ X_VA(t).inverse() @ X_VB)

    def with_filter(name):
        def make(scen, camera):
            scen = make_scenario(filter=name)
            return LandingPadEstimator.from_configs(scen.pad_estimator, scen.pad, camera)
        return make

    diagram, world, (kalman, smooth) = estimator_diagram(
        scenario, render_state, hover_state(X_VB),
        [with_filter("kalman"), with_filter("exponential")])
    simulator = Simulator(diagram)
    root = simulator.get_mutable_context()
    errors = {"kalman": [], "exponential": []}
    t = 2.0
    while t <= 2.5 + 1e-9:
        simulator.AdvanceTo(t)
        for name, est in (("kalman", kalman), ("exponential", smooth)):
            pad = est.GetOutputPort("pad_estimate").Eval(est.GetMyContextFromRoot(root))
            assert pad.valid
            errors[name].append(np.linalg.norm(pad.position_at(t) - X_VA(t).translation()))
        t += 0.1
    assert max(errors["kalman"]) < 0.05, errors["kalman"]
    pad = kalman.GetOutputPort("pad_estimate").Eval(kalman.GetMyContextFromRoot(root))
    assert np.linalg.norm(pad.v_W - v_pad) < 0.1
    assert min(errors["exponential"]) > 0.3


@pytest.fixture(scope="module")
def still_frame():
    scenario = make_scenario()
    renderer = PoseRenderer(scenario.vehicle, scenario.world, scenario.pad, scenario.sensors)
    K = renderer.camera_model.intrinsics.K
    X_WC = camera_over_pad(renderer.X_WA, K, 1.0, math.radians(5.0), 0.5, 0.3, (300.0, 260.0))
    X_WB = X_WC @ renderer.camera_model.X_BC.inverse()
    image = ImageRgba8U(640, 480)
    image.mutable_data[:] = renderer.render(X_WB)
    return scenario, renderer, X_WB, image


def run_on_frame(scenario, camera, image, state=None, connect_state=True):
    est = LandingPadEstimator.from_configs(scenario.pad_estimator, scenario.pad, camera)
    simulator = Simulator(est)
    context = simulator.get_mutable_context()
    est.GetInputPort("down_image").FixValue(context, image)
    est.GetInputPort("down_image_time").FixValue(context, [0.0])
    if connect_state:
        est.GetInputPort("state_estimate").FixValue(context, state)
    simulator.AdvanceTo(0.015)
    return (est.GetOutputPort("pad_estimate").Eval(context),
            est.GetOutputPort("pad_relative").Eval(context), est.estimator_state(context))


@pytest.mark.parametrize("roll_error_deg, accepted", [(0.0, True), (10.0, True), (30.0, False)])
def test_normal_gate_against_the_attitude(still_frame, roll_error_deg, accepted):
    """An attitude error tilts the computed pad normal: within pi/8 of vertical it is used,
    beyond it rejected; pad_relative comes from the image either way."""
    scenario, renderer, X_WB, image = still_frame
    X_wrong = RigidTransform(RotationMatrix.MakeXRotation(math.radians(roll_error_deg))
                             @ X_WB.rotation(), X_WB.translation())
    pad, relative, state = run_on_frame(scenario, renderer.camera_model, image,
                                        body_state(X_wrong))
    assert relative.visible
    X_CA = renderer.camera_model.X_WC(X_WB).inverse() @ renderer.X_WA
    assert within_range_tolerance(relative.X_CA.translation(), X_CA.translation(), np.zeros(3))
    assert pad.valid is accepted and pad.visible is accepted
    assert state.last_result.normal_angle == pytest.approx(math.radians(roll_error_deg), abs=0.02)
    assert state.last_result.status == ("fit" if accepted else "normal")


@pytest.mark.parametrize("connect", [True, False])
def test_no_state_estimate_still_gives_pad_relative(still_frame, connect):
    scenario, renderer, X_WB, image = still_frame
    pad, relative, state = run_on_frame(scenario, renderer.camera_model, image,
                                        np.full(13, np.nan), connect_state=connect)
    assert relative.visible and not pad.valid and not pad.visible
    assert state.last_result.status == "no_state"
    assert np.all(np.isfinite(pad.X_WA.GetAsMatrix4())) and np.all(np.isfinite(pad.covariance))


def test_wrong_image_size_is_named(still_frame):
    scenario, renderer, X_WB, _ = still_frame
    with pytest.raises(Exception, match="down_image is 320x240"):
        run_on_frame(scenario, renderer.camera_model, ImageRgba8U(320, 240), body_state(X_WB))
