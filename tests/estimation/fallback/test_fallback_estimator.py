"""FallbackEstimator in a small Drake diagram: a recorded IMU, baro and rangefinder (sampled
from a known vertical flight with a tilted, biased IMU) through TrajectorySources."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from vioquad_drake.core.port_types import GRAVITY
from vioquad_drake.core.rotations import quat_to_rotation, quat_to_yaw
from vioquad_drake.estimation.fallback.fallback_estimator import FallbackEstimator

RATE = 200.0
Z0, YAW = 0.12, 0.7
GYRO_BIAS = np.array([0.012, -0.008, 0.004])
TILT = 0.03                                   # rad of roll, held (a steady drag, say)


def z_of(t):
    """Rest 1.5 s, then up to 2 m in 5 s (cosine), then hover."""
    s = np.clip((t - 1.5) / 5.0, 0.0, 1.0)
    w = math.pi / 5.0
    inside = (t > 1.5) & (t < 6.5)
    return (Z0 + (2.0 - Z0) * (1 - np.cos(math.pi * s)) / 2,
            np.where(inside, (2.0 - Z0) * w * np.sin(math.pi * s) / 2, 0.0),
            np.where(inside, (2.0 - Z0) * w * w * np.cos(math.pi * s) / 2, 0.0))


def recorded(t_end=12.0, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, t_end, 1.0 / RATE)
    z, v, a = z_of(t)
    R = np.array([[1, 0, 0], [0, math.cos(TILT), -math.sin(TILT)], [0, math.sin(TILT), math.cos(TILT)]])
    # Level thrust balance with the roll: f_W = [0, 0, g + a]; body f = R^T f_W.
    f = (R.T @ np.stack([np.zeros_like(a), np.zeros_like(a), GRAVITY + a])).T
    f += 0.028 * rng.standard_normal(f.shape)
    gyro = GYRO_BIAS + 0.0024 * rng.standard_normal((len(t), 3))
    imu = np.hstack([f, gyro])
    baro = np.stack([z + 0.4 + 0.1 * rng.standard_normal(len(t)), np.ones(len(t))], axis=1)
    baro[np.arange(len(t)) % 4 != 0] = np.nan     # held below: 50 Hz
    ranges = np.stack([z / math.cos(TILT) + 0.02 * rng.standard_normal(len(t)), np.ones(len(t))],
                      axis=1)
    ranges[np.arange(len(t)) % 10 != 0] = np.nan  # 20 Hz
    for y in (baro, ranges):                       # zero-order hold between samples
        for k in range(1, len(t)):
            if np.isnan(y[k, 0]):
                y[k] = y[k - 1]
    return t, imu, baro, ranges


def build(with_baro=True, with_range=True):
    t, imu, baro, ranges = recorded()
    builder = DiagramBuilder()
    est = builder.AddNamedSystem("fallback_estimator", FallbackEstimator(
        rate_hz=RATE, initial_yaw=YAW, initial_height=Z0, with_barometer=with_baro,
        with_rangefinder=with_range))
    for name, data, present in (("imu", imu, True), ("barometer", baro, with_baro),
                                ("rangefinder", ranges, with_range)):
        if present:
            source = builder.AddSystem(TrajectorySource(
                PiecewisePolynomial.ZeroOrderHold(t, data.T)))
            builder.Connect(source.get_output_port(), est.GetInputPort(name))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    return est, simulator


def test_initialises_at_rest_then_tracks_attitude_bias_and_height():
    est, simulator = build()
    context = simulator.get_mutable_context()
    ctx = est.GetMyContextFromRoot(context)
    simulator.AdvanceTo(0.3)
    np.testing.assert_array_equal(est.GetOutputPort("attitude").Eval(ctx), np.zeros(7))
    assert est.GetOutputPort("vertical").Eval(ctx)[2] == 0.0
    simulator.AdvanceTo(1.0)
    mem = est.memory(ctx)
    assert mem.initialised and mem.t_initialised == pytest.approx(0.5, abs=0.02)
    simulator.AdvanceTo(12.0)
    attitude = est.GetOutputPort("attitude").Eval(ctx)
    R = quat_to_rotation(attitude[0:4])
    roll = math.atan2(R[2, 1], R[2, 2])
    assert roll == pytest.approx(TILT, abs=math.radians(0.3))
    assert quat_to_yaw(attitude[0:4]) == pytest.approx(YAW, abs=0.02)   # z bias learnt at rest
    np.testing.assert_allclose(attitude[4:7], 0.0, atol=0.01)           # bias-corrected rate
    z, vz, valid = est.GetOutputPort("vertical").Eval(ctx)
    assert valid == 1.0
    assert z == pytest.approx(2.0, abs=0.05) and vz == pytest.approx(0.0, abs=0.05)
    status = est.GetOutputPort("fallback_status").Eval(ctx)
    np.testing.assert_array_equal(status[0:4], [1, 1, 1, 1])
    np.testing.assert_allclose(status[4:7], GYRO_BIAS, atol=0.003)
    assert est.memory(ctx).vertical.x[2] == pytest.approx(0.4, abs=0.05)   # baro offset


def test_without_height_sensors_the_vertical_is_not_valid():
    est, simulator = build(with_baro=False, with_range=False)
    assert not est.HasInputPort("barometer") and not est.HasInputPort("rangefinder")
    simulator.AdvanceTo(3.0)
    ctx = est.GetMyContextFromRoot(simulator.get_context())
    assert est.memory(ctx).initialised
    assert est.GetOutputPort("vertical").Eval(ctx)[2] == 0.0


def test_no_initialisation_while_moving_and_never_nan():
    builder = DiagramBuilder()
    est = builder.AddSystem(FallbackEstimator(rate_hz=RATE))
    shaking = builder.AddSystem(ConstantVectorSource([0.0, 0.0, GRAVITY + 1.0, 0.0, 0.0, 0.2]))
    builder.Connect(shaking.get_output_port(), est.GetInputPort("imu"))
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(2.0)
    ctx = est.GetMyContextFromRoot(simulator.get_context())
    assert not est.memory(ctx).initialised
    for name in ("attitude", "vertical", "fallback_status"):
        assert np.all(np.isfinite(est.GetOutputPort(name).Eval(ctx)))
