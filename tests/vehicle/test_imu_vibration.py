"""Rotor vibration in the IMU's samples, against physics: the sampled line sits at the alias
frequency worked out by hand with the Butterworth gain worked out by hand; a ramping rotor's
samples equal a brute-force simulation (the continuous signal at 20 kHz through scipy's
Butterworth, decimated); stopped rotors do not shake; the hover statistics are the calibrated
ones, in the pure functions and in ImuNoise."""

import dataclasses
import math

import numpy as np
import pytest
from pydrake.common import RandomDistribution, RandomGenerator
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, RandomSource, VectorLogSink
from scipy import signal

from vioquad_drake.config.imu_vibration_config import ImuVibrationConfig
from vioquad_drake.config.scenario import ImuConfig, ScenarioError, scenario_from_text
from vioquad_drake.vehicle.imu_noise import NOISE_SIZE, ImuNoise
from vioquad_drake.vehicle.imu_vibration import (advance_phases, direction_table, hover_std,
                                                 phase_offsets, rotor_speeds, vibration_model,
                                                 vibration_sample)

RATE = 200.0
K_T = 5.84e-6                          # RotorConfig's thrust coefficient, N/(rad/s)^2
MASS = 1.5                             # the project's quadrotor (models/quadrotor.sdf), kg
HOVER_THRUST = MASS * 9.81 / 4         # per rotor, N
HOVER_SPEED = math.sqrt(HOVER_THRUST / K_T)    # ~794 rad/s, ~126 Hz


def one_line(harmonic_index, accel=2.0, gyro=0.1, **changes):
    """A config with only one harmonic, unit axis weights and no speed spread."""
    a = [0.0, 0.0, 0.0]
    g = [0.0, 0.0, 0.0]
    a[harmonic_index], g[harmonic_index] = accel, gyro
    return dataclasses.replace(ImuVibrationConfig(), enabled=True, accel_amplitude=a,
                               gyro_amplitude=g, accel_axis_weights=[1.0, 1.0, 1.0],
                               gyro_axis_weights=[1.0, 1.0, 1.0], speed_spread=0.0, **changes)


def sampled(config, thrusts_at, seconds, hover_thrust=HOVER_THRUST):
    """The pure functions run as ImuNoise runs them: (times, vibration (n, 6)) at 200 Hz for
    rotor thrusts `thrusts_at(t)` (4, N)."""
    model = vibration_model(config, K_T, hover_thrust)
    t = np.arange(round(seconds * RATE)) / RATE
    theta, omega_prev, out = np.zeros(4), None, []
    for k, tk in enumerate(t):
        thrusts = np.asarray(thrusts_at(tk), dtype=float)
        omega = rotor_speeds(thrusts, K_T, model.factors)
        if k > 0:
            theta = advance_phases(theta, omega_prev, omega, tk - t[k - 1])
        out.append(vibration_sample(model, theta, omega, thrusts))
        omega_prev = omega
    return t, np.array(out)


def butterworth_gain(f, fc, order):
    """|H| of the Butterworth low-pass, by its definition."""
    return 1.0 / math.sqrt(1.0 + (f / fc) ** (2 * order))


def alias(f, rate=RATE):
    return abs(f - round(f / rate) * rate)


@pytest.mark.parametrize("harmonic_index, harmonic", [(0, 1), (1, 2), (2, 4)])
def test_a_constant_rotor_shows_up_at_its_alias_with_the_filter_gain(harmonic_index, harmonic):
    omega = 800.0                                        # rad/s: 127.32 Hz
    thrust = K_T * omega ** 2
    f = harmonic * omega / (2 * math.pi)                 # 127.3, 254.6, 509.3 Hz
    expected_f = alias(f)                                # 72.7, 54.6, 90.7 Hz
    fc, order = 80.0, 2
    config = one_line(harmonic_index, cutoff_hz=fc, filter_order=order)
    # One rotor only, at the amplitudes' reference thrust.
    t, v = sampled(config, lambda _: [thrust, 0.0, 0.0, 0.0], 10.0, hover_thrust=thrust)
    spectrum = np.abs(np.fft.rfft(v * np.hanning(len(t))[:, None], axis=0))
    freqs = np.fft.rfftfreq(len(t), 1.0 / RATE)
    for columns, amplitude in ((slice(0, 3), 2.0), (slice(3, 6), 0.1)):
        peak = freqs[np.argmax(spectrum[:, columns].sum(axis=1))]
        assert abs(peak - expected_f) <= freqs[1]
        # The line's amplitude per axis at exactly the alias frequency; its norm over the axes
        # is A |H| (the direction is a unit vector with unit weights).
        basis = np.exp(-2j * math.pi * expected_f * t)
        per_axis = 2.0 * np.abs(basis @ v[:, columns]) / len(t)
        np.testing.assert_allclose(np.linalg.norm(per_axis),
                                   amplitude * butterworth_gain(f, fc, order), rtol=0.02)


@pytest.mark.parametrize("internal_rate_hz", [0.0, 20000.0])
@pytest.mark.parametrize("harmonic_index, harmonic", [(0, 1), (1, 2), (2, 4)])
def test_a_ramping_rotor_matches_the_filtered_continuous_signal_decimated(
        harmonic_index, harmonic, internal_rate_hz):
    """Rotor 0 ramps 110 -> 140 Hz in 2 s; the brute force builds its vibration at 20 kHz from
    the exact angle, filters it with scipy's Butterworth and keeps every 100th sample."""
    fs, fc, order, seconds = 20000.0, 80.0, 2, 2.0
    w0, w1 = 2 * math.pi * 110.0, 2 * math.pi * 140.0
    alpha = (w1 - w0) / seconds
    config = one_line(harmonic_index, cutoff_hz=fc, filter_order=order,
                      internal_rate_hz=internal_rate_hz)
    t, v = sampled(config, lambda tk: [K_T * (w0 + alpha * tk) ** 2, 0.0, 0.0, 0.0], seconds)

    tf = np.arange(round(seconds * fs)) / fs
    omega = w0 + alpha * tf
    theta = w0 * tf + 0.5 * alpha * tf ** 2
    phi = phase_offsets()[0, harmonic_index]
    d = direction_table(config.accel_amplitude, config.gyro_amplitude,
                        config.accel_axis_weights, config.gyro_axis_weights)[harmonic_index]
    continuous = (omega / HOVER_SPEED) ** 2 * np.sin(harmonic * theta + phi)
    b, a = signal.butter(order, fc, fs=fs)
    reference = signal.lfilter(b, a, continuous)[::round(fs / RATE)][:, None] * d

    settled = t > 0.1           # the filter's start-up transient (~2 / (2 pi fc)) is over
    scale = np.abs(reference[settled]).max()
    assert scale > 1e-3         # the line passes the filter enough to be compared
    error = np.abs(v[settled] - reference[settled]).max()
    assert error < 0.03 * scale, (error, scale)


def test_stopped_rotors_do_not_shake():
    config = dataclasses.replace(ImuVibrationConfig(), enabled=True)
    _, v = sampled(config, lambda _: [0.0, 0.0, 0.0, 0.0], 0.5)
    assert np.all(v == 0.0)
    _, v = sampled(config, lambda _: [-0.1, 0.0, -2.0, 0.0], 0.5)    # never a negative speed
    assert np.all(v == 0.0)


# The calibration (vehicle/imu_vibration.py): EuRoC V1_01 on the ground with rotors running,
# per axis, accel 0.2-1.3 m/s^2 and gyro 0.01-0.1 rad/s; the defaults aim at ~0.5, 0.3, 0.5
# and 0.025, 0.035, 0.025.
ACCEL_RANGE, GYRO_RANGE = (0.2, 1.3), (0.01, 0.1)
DEFAULT_TARGET = [0.5, 0.3, 0.5, 0.025, 0.035, 0.025]


def assert_calibrated(v):
    std = v.std(axis=0)
    assert np.all((ACCEL_RANGE[0] < std[0:3]) & (std[0:3] < ACCEL_RANGE[1])), std
    assert np.all((GYRO_RANGE[0] < std[3:6]) & (std[3:6] < GYRO_RANGE[1])), std
    np.testing.assert_allclose(std, DEFAULT_TARGET, rtol=0.2)
    return std


@pytest.fixture(scope="module")
def hover_vibration():
    config = dataclasses.replace(ImuVibrationConfig(), enabled=True)
    return config, sampled(config, lambda _: [HOVER_THRUST] * 4, 10.0)


def test_at_hover_the_vibration_has_the_calibrated_spread(hover_vibration):
    config, (t, v) = hover_vibration
    std = assert_calibrated(v)
    # The rotors' lines beat (speed_spread): over 10 s the spread is their incoherent sum.
    np.testing.assert_allclose(std, hover_std(config, HOVER_SPEED), rtol=0.1)
    # Half-second blocks vary, as the real data's do, but stay near the range.
    blocks = v[: len(t) // 100 * 100].reshape(-1, 100, 6).std(axis=1)
    assert np.all(blocks[:, 0:3] < 2.0 * ACCEL_RANGE[1]) and np.all(blocks[:, 0:3] > 0.1)


def test_the_vibration_scales_with_thrust(hover_vibration):
    config, (_, v) = hover_vibration
    _, half = sampled(config, lambda _: [0.5 * HOVER_THRUST] * 4, 10.0)
    # Half the thrust: 0.707 of the speed, so the lines move and the filter passes more of
    # them; the amplitude before the filter halves.
    ratio = half.std(axis=0) / v.std(axis=0)
    assert np.all(ratio > 0.5) and np.all(ratio < 1.5)
    assert np.all(half.std(axis=0) > 0.0)


# ---- ImuNoise -------------------------------------------------------------------------------

TRUTH = np.array([0.1, -0.2, 9.81, 0.01, 0.02, -0.03])


def imu_samples(config, thrusts, seconds, seed=3, **imu_kwargs):
    """ImuNoise on a constant truth and constant rotor thrusts: (times, imu (n, 6))."""
    builder = DiagramBuilder()
    from tests.vehicle.test_imu_noise import connect_truth
    noise = builder.AddSystem(ImuNoise(config, **imu_kwargs))
    ports = {}
    for name, value in (("accel", TRUTH[0:3]), ("gyro", TRUTH[3:6]), ("rotor_thrusts", thrusts)):
        ports[name] = builder.AddSystem(
            ConstantVectorSource(np.asarray(value, dtype=float))).get_output_port()
    connect_truth(builder, noise, ports["accel"], ports["gyro"])
    builder.Connect(ports["rotor_thrusts"], noise.GetInputPort("rotor_thrusts"))
    random = builder.AddSystem(RandomSource(RandomDistribution.kGaussian, NOISE_SIZE, 1.0 / RATE))
    builder.Connect(random.get_output_port(), noise.GetInputPort("noise"))
    sinks = {}
    for name, size in (("imu", 6), ("imu_time", 1)):
        sinks[name] = builder.AddSystem(VectorLogSink(size, 1.0 / RATE))
        builder.Connect(noise.GetOutputPort(name), sinks[name].get_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    diagram.SetRandomContext(context, RandomGenerator(seed))
    simulator.AdvanceTo(seconds)
    t = sinks["imu_time"].FindLog(context).data()[0]
    data = sinks["imu"].FindLog(context).data().T
    _, first = np.unique(t, return_index=True)     # one row per IMU sample
    first = first[t[first] >= 0.0]
    return t[first], data[first]


def with_vibration(enabled=True, **imu):
    vibration = dataclasses.replace(ImuVibrationConfig(), enabled=enabled)
    return ImuConfig(vibration=vibration, **imu)


ROTORS = {"thrust_coefficient": K_T, "hover_thrust": HOVER_THRUST}


def test_imu_noise_with_vibration_at_hover_has_the_calibrated_spread_and_the_model():
    quiet = {"accel_noise_density": 0.0, "gyro_noise_density": 0.0, "bias_walk": False}
    t, imu = imu_samples(with_vibration(**quiet), [HOVER_THRUST] * 4, 5.0, **ROTORS)
    np.testing.assert_allclose(np.diff(t), 1.0 / RATE, atol=1e-9)
    assert_calibrated(imu - TRUTH)
    # Exactly the pure functions' series (the system adds nothing of its own).
    _, v = sampled(with_vibration().vibration, lambda _: [HOVER_THRUST] * 4, t[-1] + 0.5 / RATE)
    np.testing.assert_allclose(imu - TRUTH, v, atol=1e-9)
    # With the white noise on, the spread is the two in quadrature (the noise is ~0.03).
    _, noisy = imu_samples(with_vibration(), [HOVER_THRUST] * 4, 5.0, **ROTORS)
    assert_calibrated(noisy - TRUTH)


def test_imu_noise_without_vibration_or_with_stopped_rotors_is_unchanged():
    off_t, off = imu_samples(with_vibration(False), [HOVER_THRUST] * 4, 1.0)
    _, stopped = imu_samples(with_vibration(True), [0.0] * 4, 1.0, **ROTORS)
    _, off_hover = imu_samples(with_vibration(False), [HOVER_THRUST] * 4, 1.0, **ROTORS)
    np.testing.assert_array_equal(stopped, off)
    np.testing.assert_array_equal(off_hover, off)
    assert len(off_t) >= RATE


def test_imu_noise_needs_the_rotors_for_vibration():
    with pytest.raises(ValueError, match="thrust_coefficient"):
        ImuNoise(with_vibration())


def test_the_vibration_section_loads_off_by_default_and_checks_its_filter():
    assert not scenario_from_text("{}").sensors.imu.vibration.enabled
    on = scenario_from_text("{}", overrides=["sensors.imu.vibration.enabled=true",
                                             "sensors.imu.vibration.cutoff_hz=60"])
    assert on.sensors.imu.vibration.enabled and on.sensors.imu.vibration.cutoff_hz == 60.0
    with pytest.raises(ScenarioError, match="internal_rate_hz"):
        scenario_from_text("sensors: {imu: {vibration: {internal_rate_hz: 100.0}}}\n")
