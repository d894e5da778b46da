"""core/sample_times.py against Drake's own scheduling: a sensor's sample at a plant step's
instant sees the plant before that step (the state of its stamp), at every sample."""

import math

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from vioquad_drake.core.sample_times import sample_period

STEP = 0.002          # the plant's discrete step (vehicle.time_step)


class _Stepper(LeafSystem):
    """A discrete 'plant': its state counts the steps it has taken."""

    def __init__(self):
        super().__init__()
        state = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=STEP, offset_sec=0.0,
                                                update=self._step)
        self.DeclareStateOutputPort("steps", state)

    def _step(self, context, state):
        state.get_mutable_vector().SetAtIndex(0, context.get_discrete_state_vector()[0] + 1)


class _Sampler(LeafSystem):
    """A sensor as the vehicle's are: an unrestricted update at its period reads the plant."""

    def __init__(self, period):
        super().__init__()
        self._in = self.DeclareVectorInputPort("steps", 1)
        self.DeclareAbstractState(AbstractValue.Make([]))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_sec=period, offset_sec=0.0,
                                                    update=self._sample)

    def _sample(self, context, state):
        samples = list(context.get_abstract_state(0).get_value())
        samples.append((context.get_time(), float(self._in.Eval(context)[0])))
        state.get_mutable_abstract_state(0).set_value(samples)


def late_samples(period, seconds):
    """Samples at a step's instant that saw the plant after that step, and all samples."""
    builder = DiagramBuilder()
    stepper = builder.AddSystem(_Stepper())
    sampler = builder.AddSystem(_Sampler(period))
    builder.Connect(stepper.get_output_port(), sampler.get_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(seconds)
    context = sampler.GetMyContextFromRoot(simulator.get_context())
    samples = np.array(context.get_abstract_state(0).get_value())
    t, steps = samples[:, 0], samples[:, 1]
    on_step = np.abs(t / STEP - np.round(t / STEP)) < 1e-6
    # before the step at t = n STEP the plant has taken n steps (those at 0 .. (n - 1) STEP)
    late = on_step & (steps > np.round(t / STEP))
    return int(np.count_nonzero(late)), samples


def test_plain_periods_let_some_frames_see_the_next_step():
    """What the module is for: at 20 Hz, 1 / 20 puts frames like 0.15 s a few ulps after the
    plant's step there."""
    late, _ = late_samples(1.0 / 20.0, 2.0)
    assert late >= 5


@pytest.mark.parametrize("rate", [10.0, 15.0, 20.0, 25.0, 30.0, 50.0, 200.0])
def test_rounded_periods_see_the_plant_of_their_stamp(rate):
    late, samples = late_samples(sample_period(rate), 3.0)
    assert late == 0
    # the frames are where 1 / rate puts them, to far below a nanosecond
    k = np.arange(len(samples))
    assert np.max(np.abs(samples[:, 0] - k / rate)) < 1e-12


def test_no_late_sample_over_an_hour_of_frames_at_any_common_rate():
    """Drake's next event time is offset + k period: the same check without a simulator, over
    an hour of samples and plant steps of 1-5 ms."""
    for rate in (10.0, 15.0, 20.0, 25.0, 30.0, 40.0, 50.0, 100.0, 200.0, 250.0, 400.0):
        p = sample_period(rate)
        k = np.arange(1, int(3600 * rate) + 1)
        t = k * p
        for step in (0.001, 0.002, 0.004, 0.005):
            n = np.round(t / step)
            on_step = np.abs(t - n * step) < 1e-9
            assert not np.any(t[on_step] > n[on_step] * step), (rate, step)
        assert np.max(np.abs(t - k / rate)) < 1e-9
    assert math.nextafter(sample_period(20.0), 1.0) == 1.0 / 20.0
