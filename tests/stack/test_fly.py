"""`vioquad fly`'s real-time loop on a virtual clock: a diagram slower than real time skips
ahead instead of accumulating lag, an injected stall is one skip, and a diagram that keeps up
never skips. The clock is the test's own: nothing depends on the machine's speed."""

import types

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem

from vioquad_drake.config.mavlink_config import MavlinkConfig
from vioquad_drake.stack import fly as fly_module

PERIOD = 0.01


class VirtualClock:
    def __init__(self):
        self.t = 0.0

    # time module stand-in for stack.fly
    def sleep(self, seconds):
        self.t += max(seconds, 0.0)

    def perf_counter(self):
        return self.t

    monotonic = perf_counter


class SlowSystem(LeafSystem):
    """A periodic update that costs `cost` s of the virtual wall clock each time it runs."""

    def __init__(self, clock, cost):
        super().__init__()
        self.clock, self.cost = clock, cost
        self.runs = self.DeclareDiscreteState(BasicVector([0.0]))
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=PERIOD, offset_sec=0.0,
                                                update=self._update)

    def _update(self, context, state):
        self.clock.t += self.cost
        state.get_mutable_vector().SetAtIndex(0, context.get_discrete_state_vector()[0] + 1)


class FakeLink:
    def __init__(self, clock):
        self.clock, self.link_ok, self.events = clock, True, []
        self.telemetry = types.SimpleNamespace(armed=False)
        self.link_lost_time = None

    def now(self):
        return self.clock.t

    def event(self, text):
        self.events.append(text)


def run(monkeypatch, cost, duration=4.0, stall=None):
    clock = VirtualClock()
    monkeypatch.setattr(fly_module, "time", clock)
    monkeypatch.setattr(fly_module, "busy_stall", clock.sleep)
    builder = DiagramBuilder()
    system = builder.AddSystem(SlowSystem(clock, cost))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.Initialize()
    config = MavlinkConfig()
    scenario = types.SimpleNamespace(duration=duration,
                                     vehicle=types.SimpleNamespace(mavlink=config))
    built = types.SimpleNamespace(systems={"mavlink": types.SimpleNamespace(epoch=0.0)},
                                  ports={"mode": None})
    t, _, lags, skips = fly_module.advance(simulator, built, FakeLink(clock), scenario, False,
                                           stall)
    runs = system.GetMyContextFromRoot(simulator.get_context()).get_discrete_state_vector()[0]
    return config, t, np.array(lags), skips, runs


def test_a_diagram_slower_than_real_time_skips_ahead_and_its_lag_stays_bounded(monkeypatch):
    config, t, lags, skips, runs = run(monkeypatch, cost=1.5 * PERIOD)
    assert t == 4.0 and len(skips) > 5
    # Bounded by the skip threshold plus one step's work, at the end as early on.
    bound = config.skip_ahead_s + 1.5 * fly_module.STEP_S + 1e-9
    assert np.max(lags) <= bound and lags[-1] <= bound
    assert runs < 4.0 / PERIOD * 0.8            # the stale updates were dropped, not run late


def test_an_injected_stall_is_one_skip_and_no_lasting_lag(monkeypatch):
    config, t, lags, skips, runs = run(monkeypatch, cost=0.0, stall=(1.0, 0.5))
    assert len(skips) == 1
    at, skipped = skips[0]
    assert abs(at - 1.0) <= fly_module.STEP_S + 1e-9 and abs(skipped - 0.5) < 1e-6
    after = lags[np.argmax(lags) + 1:]
    assert len(after) > 10 and np.all(after <= 1e-9)


def test_a_diagram_that_keeps_up_never_skips(monkeypatch):
    _, t, lags, skips, runs = run(monkeypatch, cost=0.5 * PERIOD)
    # The lag is the work of one step (done after its time came), never more.
    assert t == 4.0 and skips == [] and np.max(lags) <= fly_module.STEP_S
    assert runs == round(4.0 / PERIOD)          # every update from 0 to 3.99 s ran


SPAWNER = """
import socket, sys, time, types
from pathlib import Path
from vioquad_drake.config.scenario import load_scenario
from vioquad_drake.core.paths import DIAGRAMS_DIR
from vioquad_drake.stack.fly import start_peer
sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM); sock.bind(("127.0.0.1", 0))
link = types.SimpleNamespace(url=f"udpin:127.0.0.1:{sock.getsockname()[1]}",
                             conn=types.SimpleNamespace(port=sock))
peer = start_peer(load_scenario(DIAGRAMS_DIR / "hardware_hover.yaml"), link, Path(sys.argv[1]))
print(peer.pid, flush=True)
time.sleep(120)
"""


def test_the_spawned_peer_ends_when_vioquad_fly_is_killed(tmp_path):
    """`vioquad fly --spawn-peer` killed hard (SIGKILL: no finally runs) takes its
    PX4-semantics peer with it instead of leaving it on the port."""
    from tests.core.test_child_process import kill_parent_then_child_is_gone
    assert kill_parent_then_child_is_gone(SPAWNER, [str(tmp_path)], settle_s=1.0, timeout_s=10.0)
