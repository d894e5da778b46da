"""Simulating a scenario's diagram with Drake's Simulator and writing the run's outputs:
DIR/summary.json, DIR/log.npz (true state, estimate, control, reference, mode), DIR/flight.png,
DIR/scenario.yaml (as flown, overrides applied) and, with Meshcat, a self-contained replay. The
run stops at the scenario's duration, or SETTLE_AFTER_END_S after the mission ends (landed or
aborted).
"""

import sys
import time
from pathlib import Path

SETTLE_AFTER_END_S = 2.0


class Progress:
    def __init__(self, total: float, enabled: bool):
        self.total, self.enabled = total, enabled
        self.start = time.perf_counter()
        self.last = -1.0

    def update(self, t: float, force=False):
        now = time.perf_counter()
        if not self.enabled or (now - self.last < 1.0 and not force):
            return
        self.last = now
        wall = now - self.start
        rtf = t / wall if wall > 0 else 0.0
        print(f"\rsim {t:7.2f} / {self.total:.1f} s   real-time factor {rtf:5.2f}",
              end="", file=sys.stderr, flush=True)

    def done(self):
        if self.enabled:
            print(file=sys.stderr)


def simulate(scenario, out: Path, meshcat=None, html: Path | None = None,
             realtime_rate: float = 0.0, progress: bool = True,
             record_euroc: Path | None = None, mcap: Path | None = None) -> dict:
    """Build, simulate and write the outputs of one run; returns the summary. `mcap`: also
    write the run there as MCAP (outputs/mcap_log.py)."""
    from pydrake.common import RandomGenerator
    from pydrake.systems.analysis import Simulator

    from vioquad_drake.core.port_types import MODES
    from vioquad_drake.outputs.run_outputs import write_outputs
    from vioquad_drake.stack.build import build_diagram

    built = build_diagram(scenario, meshcat=meshcat, euroc_dir=record_euroc, mcap_path=mcap)
    simulator = Simulator(built.diagram)
    simulator.set_target_realtime_rate(realtime_rate)
    context = simulator.get_mutable_context()
    # Drake's random sources (and any system's random parameters) draw from the scenario seed.
    built.diagram.SetRandomContext(context, RandomGenerator(scenario.seed))
    if meshcat is not None:   # live viewers get the replay under Animations too
        meshcat.StartRecording(frames_per_second=scenario.visualization.publish_hz,
                               set_visualizations_while_recording=True)
    simulator.Initialize()
    bar = Progress(scenario.duration, progress)
    terminal = {MODES.index("landed"), MODES.index("aborted")}
    mode_port = built.ports["mode"]
    ended_at = None
    wall_start = time.perf_counter()
    t = 0.0
    step = 0.25
    while t < scenario.duration - 1e-9:
        t = min(t + step, scenario.duration)
        simulator.AdvanceTo(t)
        bar.update(t)
        if mode_port is not None:
            mode = int(mode_port.Eval(mode_port.get_system().GetMyContextFromRoot(context))[0])
            if mode in terminal and ended_at is None:
                ended_at = t
            if ended_at is not None and t >= ended_at + SETTLE_AFTER_END_S:
                break
    wall = time.perf_counter() - wall_start
    if "euroc" in built.systems:
        built.systems["euroc"].finish()
    bar.update(t, force=True)
    bar.done()
    if built.overlay is not None:
        built.overlay.finish(t)
    if meshcat is not None:
        meshcat.StopRecording()
        meshcat.PublishRecording()
    summary = write_outputs(built, context, scenario, out, wall, html=html, meshcat=meshcat)
    if "mcap" in built.systems:
        from vioquad_drake.config.scenario import dump_scenario
        built.systems["mcap"].finish(summary, dump_scenario(scenario))
    return summary
