"""GtsamVio's estimator belongs to one Context: a copy of a Context stepped after the original
moved the shared estimator on is refused with VioContextError; an initialised copy gets an
estimator of its own and leaves the original's alone; two runs of one system from fresh
Contexts estimate the same. Without rendering: the synthetic take-off's IMU (tests.vio_synthetic)
and frame times at 20 Hz, the estimator in its IMU-only mode (no images needed), which
initialises at rest on the first frame and then propagates through the flight."""

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import InitializeParams, Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantValueSource, TrajectorySource
from pydrake.systems.sensors import ImageRgba8U
from pydrake.trajectories import PiecewisePolynomial

from vioquad_drake.estimation.vio.gtsam_vio import GtsamVio, VioContextError
from vioquad_drake.estimation.vio.stereo_rig import StereoRig
from vioquad_drake.estimation.vio.vio_estimator import VioParams

from tests.vio_synthetic import lawnmower_flight, truth_at

FPS = 20.0
START = (0.0, 0.0, 0.1)
T_COPY, T_END = 1.5, 2.5          # at rest until 1.0 s, then climbing
FLIGHT = lawnmower_flight(duration=3.0, rest=1.0, seed=4, start=START)


class FrameClock(LeafSystem):
    """`time` (1): the capture time of the newest frame at FPS."""

    def __init__(self):
        super().__init__()
        self.DeclareVectorOutputPort(
            "time", 1, lambda c, out: out.SetFromVector([np.floor(c.get_time() * FPS + 1e-9)
                                                         / FPS]))


def vio_on_flight():
    rig = StereoRig(64, 48, 50.0, 50.0, 31.5, 23.5, 0.1, np.eye(4))
    b = DiagramBuilder()
    vio = b.AddSystem(GtsamVio(rig, VioParams(vision=False), imu_rate_hz=200.0,
                               initial_position=START))
    imu = b.AddSystem(TrajectorySource(PiecewisePolynomial.ZeroOrderHold(FLIGHT.t_imu,
                                                                         FLIGHT.imu.T)))
    b.Connect(imu.get_output_port(), vio.GetInputPort("imu"))
    clock = b.AddSystem(FrameClock())
    image = b.AddSystem(ConstantValueSource(AbstractValue.Make(ImageRgba8U(64, 48))))
    for side in ("left", "right"):
        b.Connect(clock.get_output_port(), vio.GetInputPort(f"stereo_{side}_image_time"))
        b.Connect(image.get_output_port(), vio.GetInputPort(f"stereo_{side}_image"))
    return b.Build(), vio


def estimates(diagram, vio, context, times, initialise=True):
    """The state estimate at `times`, stepping `context` in a Simulator of its own."""
    simulator = Simulator(diagram, context)
    simulator.Initialize(InitializeParams(suppress_initialization_events=not initialise))
    port = vio.GetOutputPort("state_estimate")
    out = []
    for t in times:
        simulator.AdvanceTo(t)
        out.append(port.Eval(vio.GetMyContextFromRoot(context)).copy())
    return np.array(out)


TIMES = np.arange(0.1, T_END + 1e-9, 0.1)


@pytest.fixture(scope="module")
def reference_run():
    diagram, vio = vio_on_flight()
    return diagram, vio, estimates(diagram, vio, diagram.CreateDefaultContext(), TIMES)


def test_the_estimate_follows_the_flight(reference_run):
    diagram, vio, x = reference_run
    climbing = TIMES > 1.2
    p_true, _, _ = truth_at(FLIGHT, TIMES)
    assert np.max(p_true[climbing, 2]) > 0.3                 # it flew
    assert np.max(np.linalg.norm(x[:, 0:3] - p_true, axis=1)) < 0.05


def test_two_runs_of_one_system_estimate_the_same(reference_run):
    diagram, vio, first = reference_run
    second = estimates(diagram, vio, diagram.CreateDefaultContext(), TIMES)
    np.testing.assert_array_equal(second, first)


def test_a_copy_stepped_after_the_original_is_refused(reference_run):
    diagram, vio, _ = reference_run
    context = diagram.CreateDefaultContext()
    estimates(diagram, vio, context, [T_COPY])
    copy = context.Clone()
    simulator = Simulator(diagram, context)
    simulator.Initialize(InitializeParams(suppress_initialization_events=True))
    simulator.AdvanceTo(T_COPY + 0.1)                        # the original moves on
    with pytest.raises(VioContextError, match="another copy of the Context"):
        estimates(diagram, vio, copy, [T_COPY + 0.1], initialise=False)
    with pytest.raises(VioContextError):                     # and its estimator is not its own
        vio.estimator(vio.GetMyContextFromRoot(copy))
    simulator.AdvanceTo(T_END)                               # the original is unharmed


def test_an_initialised_copy_gets_an_estimator_of_its_own(reference_run):
    diagram, vio, reference = reference_run
    context = diagram.CreateDefaultContext()
    before = estimates(diagram, vio, context, TIMES[TIMES <= T_COPY])
    copy = context.Clone()
    # The copy restarts first (in flight: it never finds rest, so never initialises) ...
    estimates(diagram, vio, copy, [T_END])
    restarted = vio.estimator(vio.GetMyContextFromRoot(copy))
    original = vio.estimator(vio.GetMyContextFromRoot(context))
    assert restarted is not original
    assert not restarted.initialised and original.initialised
    # ... and the original goes on as if there had been no copy.
    after = estimates(diagram, vio, context, TIMES[TIMES > T_COPY], initialise=False)
    np.testing.assert_array_equal(np.concatenate([before, after]), reference)
