"""The components bench's accounting: exclusive time of nested timed calls on a clock the test
advances by hand, the rows systems are charged to, and timed callbacks in a real diagram."""

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from vioquad_drake.bench.components import ROOT, CpuLedger, component_of, instrumented


class ManualClock:
    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


def test_nested_calls_are_charged_their_own_time_only():
    clock = ManualClock()
    ledger = CpuLedger({"manual": clock})

    def inner():
        clock.now += 2.0

    def outer():
        clock.now += 1.0
        timed_inner()
        clock.now += 3.0
        timed_inner()

    timed_inner = ledger.wrap("inner", inner)
    ledger.wrap("outer", outer)()
    assert ledger.exclusive["manual"]["outer"] == 4.0
    assert ledger.exclusive["manual"]["inner"] == 4.0
    assert ledger.calls == {"inner": 2, "outer": 1}
    # Exclusive times add up to the wall of the outermost call.
    assert sum(ledger.exclusive["manual"].values()) == clock.now


def test_rows_follow_the_systems_module():
    assert component_of("vioquad_drake.control.pampc") == "controller"
    assert component_of("vioquad_drake.estimation.vio.gtsam_vio") == "vio_imu_and_glue"
    assert component_of("vioquad_drake.mission.landing_supervisor") == "supervisor"
    assert component_of("vioquad_drake.mission.descent_override") == "state_switch_and_override"
    assert component_of("vioquad_drake.vehicle.wind_force") == "vehicle.wind_force"
    assert component_of("somewhere.else") == "somewhere.else"


class _Counter(LeafSystem):
    """A 10 Hz discrete counter with an output port that reads it."""

    def __init__(self):
        super().__init__()
        self._x = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=0.1, offset_sec=0.0,
                                                update=self._update)
        self.DeclareVectorOutputPort("count", 1, self._calc)

    def _update(self, context, state):
        state.get_mutable_vector(self._x).SetAtIndex(
            0, context.get_discrete_state(self._x).GetAtIndex(0) + 1.0)

    def _calc(self, context, out):
        out.SetFromVector(context.get_discrete_state(self._x).get_value())


def test_a_diagram_built_inside_is_timed_and_behaves_the_same():
    ledger = CpuLedger()
    with instrumented(ledger):
        builder = DiagramBuilder()
        counter = builder.AddSystem(_Counter())
        diagram = builder.Build()
        simulator = Simulator(diagram)
        simulator.AdvanceTo(1.0)
    label = component_of(__name__)
    # Updates at t = 0, 0.1, ..., 0.9 (the one at 1.0 belongs to the next step).
    assert ledger.calls[label] == 10 and ledger.calls[ROOT] == 1
    context = counter.GetMyContextFromRoot(simulator.get_context())
    # The wrapped callbacks still do their work: the count, through the timed output calc.
    assert counter.get_output_port().Eval(context)[0] == 10.0
    assert ledger.calls[label] == 11
    assert all(np.isfinite(v) and v >= 0.0 for v in ledger.exclusive["thread"].values())
    # Outside the block nothing is wrapped any more.
    plain = CpuLedger()
    with instrumented(plain):
        pass
    other = _Counter()
    Simulator(other).AdvanceTo(0.5)
    assert not plain.calls
