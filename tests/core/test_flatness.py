"""Differential flatness (flatness.py): flat outputs to (4.18) [r, v, q], body rates and thrust,
checked against Drake's rotations, finite differences and the rate model (2.1) itself."""

import dataclasses

import numpy as np
import pytest
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RollPitchYaw, RotationMatrix

from vioquad_drake.config.scenario import Scenario
from vioquad_drake.core.camera_model import CameraModel
from vioquad_drake.core.flatness import flat_to_state
from vioquad_drake.core.rate_model import rate_model_dynamics
from vioquad_drake.core.rotations import quat_to_rotation
from vioquad_drake.planning.landing_planner import plan_landing
from vioquad_drake.planning.search_trajectory import plan_search

G = 9.81
PAD = np.array([4.0, 4.0, 0.0])


@pytest.fixture(scope="module")
def plans():
    """An aggressive FOV-constrained landing plan (moving away, tilted start, yawing to the pad)
    and the first part of the search lawnmower."""
    sc = Scenario()
    camera = CameraModel.from_camera_config(sc.sensors.down_camera)
    config = dataclasses.replace(sc.planner, fov=True, fov_method="sampled")
    landing = plan_landing(0.0, PAD + [-0.3, 0.2, 1.5], [-1.0, 0.0, 0.0], [-0.5, 0.0, 0.0], 0.0,
                           PAD, 1.2, np.zeros(3), config, camera, 0.1)
    assert landing.success, landing.message
    search = plan_search(0.0, [0.0, 0.0, 1.5], sc.search, sc.planner, yaw=-0.7)
    return {"landing": landing.reference, "search": search.reference}


def integrate_rate_model(reference, t_end, dt=1e-3):
    """RK4 of (2.1) from the reference's state at t0 with u(t) = the reference's (tau, omega)
    evaluated at every stage time; positions (N, 3) at the step times."""
    n = int(round((t_end - reference.t0) / dt))
    t = reference.t0 + dt * np.arange(n + 1)
    stages = np.concatenate([t, t[:-1] + 0.5 * dt])
    _, u = reference.sample_many(stages)
    u_at, u_half = u[: n + 1], u[n + 1:]
    x = reference.sample_many(t[:1])[0][0]
    out = [x[0:3].copy()]
    for k in range(n):
        k1 = rate_model_dynamics(x, u_at[k])
        k2 = rate_model_dynamics(x + 0.5 * dt * k1, u_half[k])
        k3 = rate_model_dynamics(x + 0.5 * dt * k2, u_half[k])
        k4 = rate_model_dynamics(x + dt * k3, u_at[k + 1])
        x = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        x[6:10] /= np.linalg.norm(x[6:10])
        out.append(x[0:3].copy())
    return t, np.array(out)


@pytest.mark.parametrize("name,span", [("landing", None), ("search", 8.0)])
def test_round_trip_through_the_rate_model(plans, name, span):
    ref = plans[name]
    t_end = ref.t_end if span is None else ref.t0 + span
    t, r = integrate_rate_model(ref, t_end)
    err = np.linalg.norm(r - ref.position_many(t), axis=1)
    assert err.max() < 1e-3, f"{name}: {err.max():.2e} m"


def test_attitude_matches_drake_and_the_thrust(plans):
    ref = plans["landing"]
    t = np.linspace(ref.t0, ref.t_end, 60)
    x, u = ref.sample_many(t)
    _, _, acc, _, yaw, _ = ref.flat_outputs(t)
    for xi, ui, ai, yi in zip(x, u, acc, yaw):
        R = RotationMatrix(Quaternion(xi[6:10] / np.linalg.norm(xi[6:10]))).matrix()
        # v' = g + R e3 tau must reproduce the planned acceleration (2.1).
        np.testing.assert_allclose(R[:, 2] * ui[0] - [0, 0, G], ai, atol=1e-9)
        # The planned yaw is exactly the Z-Y-X yaw of R_WB.
        assert RollPitchYaw(RotationMatrix(R)).yaw_angle() == pytest.approx(
            np.arctan2(np.sin(yi), np.cos(yi)), abs=1e-9)


def test_body_rates_match_finite_differences_of_the_attitude(plans):
    ref = plans["landing"]
    h = 1e-5
    for ti in np.linspace(ref.t0 + 0.05, ref.t_end - 0.05, 25):
        x, u = ref.sample_many(np.array([ti - h, ti, ti + h]))
        R = quat_to_rotation(x[:, 6:10])
        W = R[1].T @ (R[2] - R[0]) / (2 * h)          # R' = R [omega]x
        np.testing.assert_allclose([W[2, 1], W[0, 2], W[1, 0]], u[1, 1:4], atol=1e-6)


def test_closed_form_cases():
    # Hover: identity attitude, zero rates, tau = g.
    s = flat_to_state([[1, 2, 3]], [[0, 0, 0]], [[0, 0, 0]], [[0, 0, 0]], [0.0], [0.0])
    np.testing.assert_allclose(s.q, [[1, 0, 0, 0]], atol=1e-12)
    np.testing.assert_allclose(s.omega, 0.0, atol=1e-12)
    assert s.tau[0] == pytest.approx(G)
    # Yawing in place at 0.7 rad/s: omega = (0, 0, 0.7), q a rotation about z by the yaw.
    s = flat_to_state([[0, 0, 0]], [[0, 0, 0]], [[0, 0, 0]], [[0, 0, 0]], [0.5], [0.7])
    np.testing.assert_allclose(s.omega, [[0, 0, 0.7]], atol=1e-12)
    np.testing.assert_allclose(s.q, [[np.cos(0.25), 0, 0, np.sin(0.25)]], atol=1e-12)
    # Constant forward acceleration at yaw 0: pitch atan(a/g) about +y (nose down), tau = |a + g|.
    a = 2.0
    s = flat_to_state([[0, 0, 0]], [[0, 0, 0]], [[a, 0, 0]], [[0, 0, 0]], [0.0], [0.0])
    rpy = RollPitchYaw(RotationMatrix(s.R[0]))
    assert rpy.pitch_angle() == pytest.approx(np.arctan2(a, G), abs=1e-12)
    assert rpy.roll_angle() == pytest.approx(0.0, abs=1e-12)
    assert s.tau[0] == pytest.approx(np.hypot(a, G))
    # A jerk along y at hover rolls the body: omega_x = -j_y / tau.
    s = flat_to_state([[0, 0, 0]], [[0, 0, 0]], [[0, 0, 0]], [[0, 1.5, 0]], [0.0], [0.0])
    np.testing.assert_allclose(s.omega, [[-1.5 / G, 0, 0]], atol=1e-12)

