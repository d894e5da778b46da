"""The IMU: specific force and rate from Drake's Accelerometer/Gyroscope on the simulated body,
and the noise model's statistics (white noise by density, bias random walk, seeding, fault)."""

import math

import numpy as np
import pytest
from pydrake.common import RandomDistribution, RandomGenerator
from pydrake.multibody.math import SpatialVelocity
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, RandomSource, VectorLogSink

from vioquad_drake.config.scenario import ImuBiasStep, ImuConfig, scenario_from_text
from vioquad_drake.vehicle.imu_integrator import ImuIntegrator
from vioquad_drake.vehicle.imu_noise import NOISE_SIZE, ImuNoise, walk_step_std, white_noise_std

RATE = 200.0


# No rotor or body drag: a free fall then reads exactly zero specific force.
VACUUM = "vehicle: {aero: {rotor_drag_coefficient: 0.0, body_drag: [0.0, 0.0, 0.0]}}\n"


def imu_flight(imu_yaml, seconds, setup, seed=1):
    """SimVehicle with only the IMU (`imu_yaml`: its settings); returns (times, imu (n, 6))
    of every IMU sample."""
    from vioquad_drake.vehicle.sim_vehicle import SimVehicle
    scenario = scenario_from_text("sensors: {down_camera_enabled: false, stereo: {enabled: false}, "
                                  f"imu: {{{imu_yaml}}}}}\n" + VACUUM * setup.get("vacuum", False))
    builder = DiagramBuilder()
    vehicle = builder.AddNamedSystem("vehicle", SimVehicle(scenario.vehicle, scenario.world, scenario.pad,
                                                           sensors=scenario.sensors, faults=scenario.faults, seed=scenario.seed))
    control = builder.AddSystem(ConstantVectorSource([9.81, 0.0, 0.0, 0.0]))
    builder.Connect(control.get_output_port(), vehicle.GetInputPort("control"))
    command = builder.AddSystem(ConstantVectorSource([setup["arm"], 0.0, 0.0]))
    builder.Connect(command.get_output_port(), vehicle.GetInputPort("vehicle_command"))
    sinks = {}
    for name in ("imu", "imu_time"):
        sinks[name] = builder.AddSystem(VectorLogSink(6 if name == "imu" else 1, 1.0 / RATE))
        builder.Connect(vehicle.GetOutputPort(name), sinks[name].get_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    diagram.SetRandomContext(context, RandomGenerator(seed))
    vehicle_context = vehicle.GetMyMutableContextFromRoot(context)
    vehicle.set_body_state(vehicle_context, setup["position"])
    plant = vehicle.plant
    plant.SetFreeBodySpatialVelocity(plant.GetMyMutableContextFromRoot(context), vehicle.body,
                                     SpatialVelocity(np.asarray(setup.get("omega_W", [0, 0, 0.0])),
                                                     np.zeros(3)))
    if setup["arm"]:
        vehicle.set_rotor_thrusts(vehicle_context, [vehicle.params.hover_rotor_thrust] * 4)
    simulator.AdvanceTo(seconds)
    t = sinks["imu_time"].FindLog(context).data()[0]
    data = sinks["imu"].FindLog(context).data().T
    _, first = np.unique(t, return_index=True)     # one row per IMU sample
    first = first[t[first] >= 0.0]                 # (-1: logged before the first sample)
    return t[first], data[first]


NO_WALK = "bias_walk: false"


@pytest.fixture(scope="module")
def hover():
    return imu_flight(NO_WALK, 10.0, {"arm": 1.0, "position": [0.0, 0.0, 3.0]})


def test_samples_at_the_imu_rate(hover):
    t, _ = hover
    np.testing.assert_allclose(np.diff(t), 1.0 / RATE, atol=1e-9)
    assert t[0] == 0.0


def test_hover_specific_force_is_plus_g_and_the_noise_has_its_density(hover):
    t, imu = hover
    cfg = ImuConfig()
    steady = imu[t > 1.0]
    # At hover the thrust carries the weight: the accelerometer reads +g along body z.
    np.testing.assert_allclose(steady[:, 0:3].mean(axis=0), [0.0, 0.0, 9.81], atol=0.01)
    np.testing.assert_allclose(steady[:, 3:6].mean(axis=0), [0.0, 0.0, 0.0], atol=2e-3)
    # Detrended (the hover drifts slowly), the sample spread is density * sqrt(rate).
    detrended = steady - np.array([np.convolve(c, np.ones(41) / 41, mode="same")
                                   for c in steady.T]).T
    core = detrended[40:-40] * math.sqrt(41 / 40)
    std = core.std(axis=0)
    np.testing.assert_allclose(std[0:3], white_noise_std(cfg.accel_noise_density, RATE), rtol=0.1)
    np.testing.assert_allclose(std[3:6], white_noise_std(cfg.gyro_noise_density, RATE), rtol=0.1)


def test_free_fall_reads_zero_and_the_gyro_reads_the_spin():
    """Disarmed, high up, in vacuum, spinning about the body z (a principal axis): no specific
    force, and the gyro's mean is the spin (Drake's Accelerometer with gravity, Gyroscope in B)."""
    t, imu = imu_flight(NO_WALK, 1.0, {"arm": 0.0, "position": [0.0, 0.0, 30.0], "vacuum": True,
                                       "omega_W": [0.0, 0.0, 1.5]})
    late = imu[t > 0.3]      # the rotors' thrust has decayed (30 ms lag)
    np.testing.assert_allclose(late[:, 0:3].mean(axis=0), 0.0, atol=0.01)
    np.testing.assert_allclose(late[:, 3:6].mean(axis=0), [0.0, 0.0, 1.5], atol=2e-3)


def connect_truth(builder, noise, accel_port, gyro_port, time_step=0.002):
    """The true signal into ImuNoise: `accel` and `gyro`, and their running integral through
    an ImuIntegrator at `time_step` (what SimVehicle wires for `sampling: mean`)."""
    integrator = builder.AddSystem(ImuIntegrator(time_step))
    for name, port in (("accel", accel_port), ("gyro", gyro_port)):
        builder.Connect(port, noise.GetInputPort(name))
        builder.Connect(port, integrator.GetInputPort(name))
    builder.Connect(integrator.GetOutputPort("integral"), noise.GetInputPort("integral"))


def noise_only_diagram(config, bias_step=None):
    """ImuNoise on a constant true signal, with its RandomSource."""
    builder = DiagramBuilder()
    noise = builder.AddSystem(ImuNoise(config, bias_step))
    truth = [0.1, -0.2, 9.81, 0.01, 0.02, -0.03]
    accel = builder.AddSystem(ConstantVectorSource(truth[0:3]))
    gyro = builder.AddSystem(ConstantVectorSource(truth[3:6]))
    random = builder.AddSystem(RandomSource(RandomDistribution.kGaussian, NOISE_SIZE,
                                            1.0 / config.rate_hz))
    connect_truth(builder, noise, accel.get_output_port(), gyro.get_output_port())
    builder.Connect(random.get_output_port(), noise.GetInputPort("noise"))
    diagram = builder.Build()
    return diagram, noise, np.array(truth)


def run_noise(diagram, noise, seed, seconds):
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    diagram.SetRandomContext(context, RandomGenerator(seed))
    simulator.AdvanceTo(seconds)
    c = noise.GetMyContextFromRoot(context)
    return (noise.GetOutputPort("imu").Eval(c).copy(), noise.GetOutputPort("imu_bias").Eval(c).copy())


@pytest.mark.slow      # by CPU time: make test-fast leaves it out
def test_bias_spread_over_seeds_follows_the_random_walk_law():
    """No white noise: the measurement minus the truth is the bias, whose spread over seeds
    after T seconds is random_walk * sqrt(T) (and zero mean)."""
    config = ImuConfig(gyro_noise_density=0.0, accel_noise_density=0.0,
                       gyro_random_walk=2e-3, accel_random_walk=3e-2)
    diagram, noise, truth = noise_only_diagram(config)
    spreads = {}
    for T in (0.5, 2.0):
        biases = np.array([run_noise(diagram, noise, seed, T)[0] - truth
                           for seed in range(200)])
        spreads[T] = biases.std(axis=0)
        walk = np.repeat([config.accel_random_walk, config.gyro_random_walk], 3)
        # The bias in the sample at T has accumulated round(T * rate) + 1 increments.
        n = round(T * config.rate_hz) + 1
        expected = walk * math.sqrt(n / config.rate_hz)
        np.testing.assert_allclose(spreads[T], expected, rtol=0.15)
        assert np.all(np.abs(biases.mean(axis=0)) < 4 * expected / math.sqrt(200))
    assert walk_step_std(1.0, 100.0) == pytest.approx(0.1)


def test_same_seed_same_noise_other_seed_other_noise():
    diagram, noise, _ = noise_only_diagram(ImuConfig())
    a = run_noise(diagram, noise, 7, 0.2)[0]
    b = run_noise(diagram, noise, 7, 0.2)[0]
    c = run_noise(diagram, noise, 8, 0.2)[0]
    np.testing.assert_array_equal(a, b)
    assert np.all(a != c)


def test_bias_step_fault_adds_its_offset_from_its_time():
    config = ImuConfig(gyro_noise_density=0.0, accel_noise_density=0.0, bias_walk=False)
    step = ImuBiasStep(time=0.3, accel=[0.5, 0.0, -0.2], gyro=[0.0, 0.01, 0.0])
    diagram, noise, truth = noise_only_diagram(config, step)
    before, bias_before = run_noise(diagram, noise, 0, 0.295)
    after, bias_after = run_noise(diagram, noise, 0, 0.31)
    np.testing.assert_allclose(before, truth, atol=1e-12)
    np.testing.assert_allclose(after - truth, [0.5, 0.0, -0.2, 0.0, 0.01, 0.0], atol=1e-12)
    np.testing.assert_allclose(bias_after, after - truth, atol=1e-12)
    np.testing.assert_allclose(bias_before, 0.0)


def test_initial_bias_is_in_every_sample():
    config = ImuConfig(gyro_noise_density=0.0, accel_noise_density=0.0, bias_walk=False,
                       accel_bias_initial=[0.1, 0.0, 0.0], gyro_bias_initial=[0.0, 0.0, 0.002])
    diagram, noise, truth = noise_only_diagram(config)
    y, b = run_noise(diagram, noise, 0, 0.1)
    np.testing.assert_allclose(y - truth, [0.1, 0, 0, 0, 0, 0.002], atol=1e-12)
    np.testing.assert_allclose(b, [0.1, 0, 0, 0, 0, 0.002], atol=1e-12)
