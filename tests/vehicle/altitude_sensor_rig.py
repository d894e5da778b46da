"""The barometer's and the rangefinder's tests' rig: a vehicle held at a pose over a pad, the
sensor fed by a seeded RandomSource, sampled in the middle of each of its periods."""

import numpy as np
from pydrake.common import RandomDistribution, RandomGenerator
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, RandomSource

from vioquad_drake.vehicle.world import pad_state_vector


def state_at(position, rpy=(0.0, 0.0, 0.0)):
    q = RollPitchYaw(rpy).ToQuaternion()
    return np.concatenate([position, np.zeros(3), [q.w(), q.x(), q.y(), q.z()], np.zeros(3)])


def pad_at(position, yaw=0.0):
    return pad_state_vector(RigidTransform(RollPitchYaw(0.0, 0.0, yaw), list(position)))


def sensor_series(sensor, port_name, noise_size, rate_hz, position, pad, seed, duration):
    """(the output before any sample, the samples (n, 2) over `duration` s) of `sensor` (a
    LeafSystem with inputs true_state, pad_state, noise) for a vehicle held at `position`."""
    builder = DiagramBuilder()
    state = builder.AddSystem(ConstantVectorSource(state_at(position)))
    pad_state = builder.AddSystem(ConstantVectorSource(pad))
    random = builder.AddSystem(RandomSource(RandomDistribution.kGaussian, noise_size,
                                            1.0 / rate_hz))
    builder.AddSystem(sensor)
    builder.Connect(state.get_output_port(), sensor.GetInputPort("true_state"))
    builder.Connect(pad_state.get_output_port(), sensor.GetInputPort("pad_state"))
    builder.Connect(random.get_output_port(), sensor.GetInputPort("noise"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    diagram.SetRandomContext(context, RandomGenerator(seed))
    port, sensor_context = sensor.GetOutputPort(port_name), sensor.GetMyContextFromRoot(context)
    before = port.Eval(sensor_context).copy()
    dt, samples = 1.0 / rate_hz, []
    for k in range(int(round(duration * rate_hz))):
        simulator.AdvanceTo(k * dt + dt / 2)
        samples.append(port.Eval(sensor_context).copy())
    return before, np.array(samples)
