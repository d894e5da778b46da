"""The IMU's samples against the vehicle's motion: with `sampling: mean` the accelerometer,
integrated the way the VIO integrates it, keeps the velocity change of a gear's impact whole;
point samples lose most of it (vehicle/imu_integrator.py). Noise-free IMU, true attitude."""

import numpy as np
import pytest
from pydrake.common import RandomGenerator
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import VectorLogSink

from vioquad_drake.config.scenario import Scenario
from vioquad_drake.core.port_types import GRAVITY
from vioquad_drake.core.rotations import quat_to_rotation
from vioquad_drake.vehicle.imu_integrator import advance_integral, interval_mean
from vioquad_drake.vehicle.sim_vehicle import SimVehicle


def drop(sampling: str, height: float = 0.35, seconds: float = 0.8, armed_thrust=None):
    """The vehicle let go at `height` (disarmed: it falls onto its gear), or flown on a constant
    command; returns (imu times, imu (n, 6), truth times, true states (m, 13)), noise off."""
    s = Scenario()
    s.sensors.down_camera_enabled = False
    s.sensors.stereo.enabled = False
    imu = s.sensors.imu
    imu.sampling = sampling
    imu.accel_noise_density = imu.gyro_noise_density = 0.0
    imu.bias_walk = False
    s.vehicle.initial_position = [1.0, 1.0, height]
    builder = DiagramBuilder()
    vehicle = builder.AddSystem(SimVehicle(s.vehicle, s.world, s.pad, sensors=s.sensors))
    period = 1.0 / imu.rate_hz
    logs = {}
    for name, size, step in (("imu", 6, period), ("imu_time", 1, period),
                             ("true_state", 13, s.vehicle.time_step)):
        logs[name] = builder.AddSystem(VectorLogSink(size, step))
        builder.Connect(vehicle.GetOutputPort(name), logs[name].get_input_port())
    for name in ("control", "vehicle_command"):
        builder.ExportInput(vehicle.GetInputPort(name), name)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    control, command = np.zeros(4), np.zeros(3)
    if armed_thrust is not None:
        control, command = np.asarray(armed_thrust, dtype=float), np.array([1.0, 0.0, 0.0])
    diagram.GetInputPort("control").FixValue(context, control)
    diagram.GetInputPort("vehicle_command").FixValue(context, command)
    diagram.SetRandomContext(context, RandomGenerator(0))
    simulator.AdvanceTo(seconds)
    t = logs["imu_time"].FindLog(context).data()[0]
    y = logs["imu"].FindLog(context).data().T
    _, first = np.unique(t, return_index=True)          # one row per sample
    first = first[t[first] >= 0.0]
    truth = logs["true_state"].FindLog(context)
    return t[first], y[first], truth.sample_times(), truth.data().T


def integrated_velocity(t, y, t_true, x_true):
    """v(t_k) from the accelerometer: v_0 + sum over samples of (R y_a + g) T, the attitude
    from the truth at each sample (true state layout: p, v, q, omega)."""
    g = np.array([0.0, 0.0, -GRAVITY])
    v = [x_true[0, 3:6]]
    for k in range(1, len(t)):
        q = x_true[min(np.searchsorted(t_true, t[k]), len(t_true) - 1), 6:10]
        v.append(v[-1] + (quat_to_rotation(q) @ y[k, 0:3] + g) * (t[k] - t[k - 1]))
    return np.array(v)


def test_a_gear_impact_is_kept_whole_by_the_mean_and_lost_by_point_samples():
    """Dropped from 0.2 m above its rest height: ~2 m/s lost in a few ms of contact. The mean
    samples, summed, follow the true vertical velocity through the impact and after it; point
    samples at 200 Hz see the impact's steps by chance and keep going down."""
    impact_speed = None
    for sampling in ("mean", "point"):
        t, y, t_true, x_true = drop(sampling)
        v = integrated_velocity(t, y, t_true, x_true)
        true_vz = np.interp(t, t_true, x_true[:, 5])
        impact_speed = -true_vz.min()
        after = t > 0.5                                   # resting on the gear
        assert np.all(np.abs(true_vz[after]) < 0.01)
        error = np.abs(v[after, 2] - true_vz[after]).max()
        if sampling == "mean":
            assert impact_speed > 1.5
            assert error < 0.01 * impact_speed, error
            assert np.abs(v[:, 2] - true_vz).max() < 0.05 * impact_speed   # through the impact
        else:
            assert error > 0.3 * impact_speed, error      # the defect the mean removes


def test_in_smooth_flight_the_mean_is_the_signal_half_a_sample_earlier():
    """Armed, a constant thrust above hover and body rates: the mean over [t_{k-1}, t_k] of a
    smooth signal is its value at the middle to second order; compared with the point
    samples interpolated there, within 1.5 % of each axis's change over the run (measured
    0.2-0.7 %; taken at the interval's end instead, the vertical force misses by 2.6 %)."""
    command = [1.2 * GRAVITY, 0.4, -0.3, 0.5]
    t_m, y_m, _, _ = drop("mean", height=1.0, seconds=0.6, armed_thrust=command)
    t_p, y_p, _, _ = drop("point", height=1.0, seconds=0.6, armed_thrust=command)
    np.testing.assert_array_equal(t_m, t_p)
    mid = 0.5 * (t_m[1:] + t_m[:-1])
    for axis in range(6):
        point_at_mid = np.interp(mid, t_p, y_p[:, axis])
        change = np.ptp(y_p[:, axis]) + 1e-9
        gap = np.abs(y_m[1:, axis] - point_at_mid)
        # the plant holds each step's acceleration for 2 ms: point samples read the step
        # that covers them, so the comparison is good to about one step's change
        assert np.percentile(gap, 95) < 0.015 * change, (axis, gap.max(), change)
    assert y_m[0] == pytest.approx(y_p[0])                # the first sample is the value


def test_the_integral_and_the_mean_of_a_held_signal():
    """The pure parts: a signal held at 2 from t = 1 to 1.5 adds 1 to its integral; the mean of
    a linear integral over any interval is its slope."""
    np.testing.assert_allclose(advance_integral([3.0, -1.0], [2.0, 0.5], 1.0, 1.5), [4.0, -0.75])
    integral = lambda t: np.array([2.0 * t, -0.5 * t])
    np.testing.assert_allclose(interval_mean(integral(0.73), integral(0.71), 0.73, 0.71),
                               [2.0, -0.5])
