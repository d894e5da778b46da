"""QuadrotorRateModel, the rate model (2.1) as a continuous LeafSystem, integrated by Drake and
compared with physics: hover, free fall, body-fixed rotation, the quaternion's norm."""

import numpy as np
import pytest
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RollPitchYaw, RotationMatrix
from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from vioquad_drake.core.port_types import GRAVITY
from vioquad_drake.core.rate_model import rate_model_dynamics, rk4_step
from vioquad_drake.vehicle.quadrotor_rate_model import QuadrotorRateModel


def simulate_model(x0, u, t_end, accuracy=1e-10):
    builder = DiagramBuilder()
    model = builder.AddSystem(QuadrotorRateModel(initial_state=x0))
    source = builder.AddSystem(ConstantVectorSource(u))
    builder.Connect(source.get_output_port(), model.get_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    # Fifth order: the same accuracy in ~1/60 of RK3's steps (10 s: 677 steps against 42608).
    ResetIntegratorFromFlags(simulator, "runge_kutta5", 0.1)
    simulator.get_mutable_integrator().set_target_accuracy(accuracy)
    simulator.AdvanceTo(t_end)
    return model.get_output_port().Eval(model.GetMyContextFromRoot(simulator.get_context()))


def test_hover_is_an_equilibrium():
    rng = np.random.default_rng(1)
    x = np.zeros(10)
    x[0:3] = rng.normal(size=3)
    yaw = 0.7
    x[6:10] = [np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]   # any yaw, level
    xdot = rate_model_dynamics(x, [GRAVITY, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(xdot, np.zeros(10), atol=1e-12)
    x_end = simulate_model(x, [GRAVITY, 0, 0, 0], 3.0)
    np.testing.assert_allclose(x_end, x, atol=1e-9)


def test_zero_thrust_is_free_fall():
    x0 = np.zeros(10)
    x0[2] = 10.0
    x0[3:6] = [1.0, -0.5, 2.0]
    x0[6:10] = RotationMatrix(RollPitchYaw(0.3, -0.2, 1.0)).ToQuaternion().wxyz()
    t = 1.3
    x = simulate_model(x0, [0.0, 0.0, 0.0, 0.0], t)
    expected_p = x0[0:3] + x0[3:6] * t + 0.5 * np.array([0, 0, -GRAVITY]) * t ** 2
    np.testing.assert_allclose(x[0:3], expected_p, atol=1e-7)
    np.testing.assert_allclose(x[3:6], x0[3:6] + np.array([0, 0, -GRAVITY]) * t, atol=1e-7)
    np.testing.assert_allclose(x[6:10], x0[6:10], atol=1e-9)   # no rate: attitude fixed


@pytest.mark.parametrize("omega", [[1.0, 0.0, 0.0], [0.0, -0.7, 0.0], [0.3, 0.4, -0.5]])
def test_constant_body_rate_rotates_as_drake_says(omega):
    omega = np.array(omega)
    R0 = RotationMatrix(RollPitchYaw(0.1, 0.2, -0.4))
    x0 = np.zeros(10)
    x0[6:10] = R0.ToQuaternion().wxyz()
    t = 1.7
    x = simulate_model(x0, np.concatenate([[GRAVITY], omega]), t)
    angle = np.linalg.norm(omega) * t
    from pydrake.common.eigen_geometry import AngleAxis

    # Body-fixed rates: R(t) = R0 * exp(t [omega]x).
    R_expected = R0 @ RotationMatrix(AngleAxis(angle, omega / np.linalg.norm(omega)))
    R_model = RotationMatrix(Quaternion(x[6:10] / np.linalg.norm(x[6:10])))
    np.testing.assert_allclose(R_model.matrix(), R_expected.matrix(), atol=1e-7)


def test_quaternion_norm_is_kept():
    x0 = np.zeros(10)
    x0[6:10] = [1.0, 0.0, 0.0, 0.0]
    x = simulate_model(x0, [GRAVITY, 2.0, -1.5, 0.8], 10.0)
    assert abs(np.linalg.norm(x[6:10]) - 1.0) < 1e-7
    # RK4 steps keep it too (to the method's order).
    x = x0.copy()
    for _ in range(1000):
        x = rk4_step(x, np.array([GRAVITY, 2.0, -1.5, 0.8]), 0.01)
    assert abs(np.linalg.norm(x[6:10]) - 1.0) < 1e-8
