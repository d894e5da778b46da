"""Flyable landing plans: every accepted plan keeps (4.21) at 1 kHz (thrust and body rates
recomputed here from the reference's own flat outputs through flatness), a yaw change of pi from
0.5 m gives a longer plan rather than a rate violation, the landing heading is the nearest one
under the pad's symmetry, and the pad layout's symmetry is found from its tags."""

import dataclasses

import numpy as np
import pytest

from vioquad_drake.config.planner_config import flight_envelope
from vioquad_drake.config.scenario import Scenario
from vioquad_drake.core.camera_model import CameraModel
from vioquad_drake.core.flatness import flat_to_state
from vioquad_drake.core.pad_layout import PadTag, multiscale_layout
from vioquad_drake.planning.flyability import layout_symmetry, nearest_heading
from vioquad_drake.planning.landing_planner import plan_landing

PAD = np.array([4.0, 4.0, 0.0])


@pytest.fixture(scope="module")
def setup():
    sc = Scenario()
    return (sc.planner, CameraModel.from_camera_config(sc.sensors.down_camera),
            flight_envelope(sc.controller.pampc, 18.67))


def rates_and_thrust(plan, hz=1000.0):
    ref = plan.reference
    t = np.linspace(ref.t0, ref.t0 + ref.duration, int(ref.duration * hz) + 1)
    s = flat_to_state(*ref.flat_outputs(t))
    return s.tau, s.omega


def assert_within(plan, env):
    tau, omega = rates_and_thrust(plan)
    assert np.all(tau >= env.tau_min - 1e-9) and np.all(tau <= env.tau_max + 1e-9)
    assert np.max(np.abs(omega[:, :2])) <= env.omega_xy_max + 1e-9
    assert np.max(np.abs(omega[:, 2])) <= env.omega_z_max + 1e-9


def test_accepted_plans_keep_the_envelope(setup):
    config, camera, env = setup
    rng = np.random.default_rng(4)
    accepted = 0
    for _ in range(12):
        h = rng.uniform(0.6, 3.0)
        r0 = PAD + np.concatenate([rng.uniform(-0.4, 0.4, 2) * h, [h]])
        v0 = rng.normal(size=3) * 0.5
        yaw0, pad_yaw = rng.uniform(-np.pi, np.pi, 2)
        p = plan_landing(0.0, r0, v0, np.zeros(3), yaw0, PAD, pad_yaw, np.zeros(3), config,
                         camera, 0.1, envelope=env, heading_symmetry=1)
        if p.success:
            accepted += 1
            assert_within(p, env)
    assert accepted >= 6


def test_yaw_change_of_pi_from_low_height_lengthens_the_plan(setup):
    config, camera, env = setup
    r0 = PAD + [0.05, 0.0, 0.5]
    same = plan_landing(0.0, r0, np.zeros(3), np.zeros(3), 0.0, PAD, 0.0, np.zeros(3), config,
                        camera, 0.1, envelope=env, heading_symmetry=1)
    turn = plan_landing(0.0, r0, np.zeros(3), np.zeros(3), 0.0, PAD, np.pi - 0.01, np.zeros(3),
                        config, camera, 0.1, envelope=env, heading_symmetry=1)
    assert same.success and turn.success, (same.message, turn.message)
    assert turn.duration > same.duration + 1.0
    assert_within(turn, env)
    _, omega = rates_and_thrust(turn)
    # The yaw really turns by about pi, within the rate bound.
    yaw_end = float(turn.reference.yaw.value(turn.t0 + turn.duration)[0, 0])
    assert abs(yaw_end) == pytest.approx(np.pi - 0.01, abs=1e-6)
    assert np.max(np.abs(omega[:, 2])) > 0.5 * env.omega_z_max


def test_nearest_heading_under_the_symmetry():
    for sym, bound in ((1, np.pi), (2, np.pi / 2), (4, np.pi / 4)):
        for yaw0 in np.linspace(-3, 3, 13):
            for pad_yaw in np.linspace(-3.1, 3.1, 17):
                end = nearest_heading(yaw0, pad_yaw, sym)
                assert abs(end - yaw0) <= bound + 1e-12
                # The end heading is the pad's, turned by a multiple of 2 pi / sym.
                k = (end - pad_yaw) / (2 * np.pi / sym)
                assert k == pytest.approx(round(k), abs=1e-9)


def test_pad_symmetry_from_its_tags():
    layout = multiscale_layout()
    assert layout_symmetry(layout.tags) == 4
    # One corner tag moved: no rotation maps the pad onto itself.
    tags = list(layout.tags)
    tags[0] = dataclasses.replace(tags[0], position=(0.3, 0.2875, 0.0))
    assert layout_symmetry(tags) == 1
    # Two tags on a line through the centre: half-turn symmetric only.
    pair = [PadTag(0, 0.1, (0.2, 0.0, 0.0)), PadTag(1, 0.1, (-0.2, 0.0, 0.0))]
    assert layout_symmetry(pair) == 2
