"""Build a scenario's diagram and simulate it with Drake's Simulator.

Writes DIR/summary.json (every key of docs/DESIGN.md), DIR/log.npz (time series of true state,
estimate, control, reference and mode), DIR/flight.png, DIR/scenario.yaml (the scenario as
flown, overrides applied) and, with --html, a self-contained Meshcat replay. Progress goes to
stderr. The run stops at --duration, or 2 s after the mission ends (landed or aborted).
"""

import argparse
import json
import sys
import time
from pathlib import Path

from vioquad_drake.core.paths import DEFAULT_SCENARIO

SETTLE_AFTER_END_S = 2.0


def add_arguments(parser: argparse.ArgumentParser):
    parser.add_argument("scenario", nargs="?", default=str(DEFAULT_SCENARIO),
                        help="scenario YAML or packaged scenario's name (default: sim_landing)")
    parser.add_argument("--out", default="out", help="output directory (default: out)")
    parser.add_argument("--duration", type=float, help="simulated seconds (default: scenario's)")
    parser.add_argument("--seed", type=int, help="seed for noise, wind and faults")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE", help="override a scenario key, e.g. pad.yaw=0.5")
    parser.add_argument("--meshcat", action="store_true", help="serve Meshcat live (prints URL)")
    parser.add_argument("--html", metavar="FILE", help="write a self-contained Meshcat replay")
    parser.add_argument("--realtime-rate", type=float, default=None,
                        help="target real-time rate (default: 1 with --meshcat, else as fast "
                        "as possible)")
    parser.add_argument("--quiet", action="store_true", help="no progress on stderr")
    parser.add_argument("--record-euroc", metavar="DIR",
                        help="also write the stereo images, IMU and ground truth as a EuRoC "
                             "ASL dataset in DIR/mav0 (vioquad_drake/outputs/euroc_recorder.py)")


def load(args):
    from vioquad_drake.config.scenario import load_scenario
    overrides = list(args.overrides)
    if args.seed is not None:
        overrides.append(f"seed={args.seed}")
    if args.duration is not None:
        overrides.append(f"duration={args.duration}")
    return load_scenario(args.scenario, overrides)


def check_output_dir(out: Path):
    from vioquad_drake.config.loader import ScenarioError
    if out.exists() and not out.is_dir():
        raise ScenarioError(f"--out {out}: exists and is not a directory")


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
             record_euroc: Path | None = None) -> dict:
    """Build, simulate and write the outputs of one run; returns the summary."""
    from pydrake.common import RandomGenerator
    from pydrake.systems.analysis import Simulator

    from vioquad_drake.stack.build import build_diagram
    from vioquad_drake.core.port_types import MODES
    from vioquad_drake.outputs.run_outputs import write_outputs

    extras = []
    if record_euroc is not None:
        from vioquad_drake.outputs.euroc_recorder import add_euroc_recorder
        extras.append(lambda w: w.systems.__setitem__("euroc", add_euroc_recorder(
            w.builder, w.vehicle, scenario, record_euroc)))
    built = build_diagram(scenario, meshcat=meshcat, extras=extras)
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
    return write_outputs(built, context, scenario, out, wall, html=html, meshcat=meshcat)


def run(args) -> int:
    scenario = load(args)
    out = Path(args.out)
    check_output_dir(out)
    meshcat = None
    if args.meshcat or args.html:
        from pydrake.geometry import Meshcat, MeshcatParams
        meshcat = Meshcat(MeshcatParams(host="localhost" if args.meshcat else "127.0.0.1"))
        if args.meshcat:
            print(f"Meshcat: {meshcat.web_url()}", file=sys.stderr)
    rate = args.realtime_rate if args.realtime_rate is not None else (1.0 if args.meshcat else 0.0)
    summary = simulate(scenario, out, meshcat=meshcat,
                       html=Path(args.html) if args.html else None,
                       realtime_rate=rate, progress=not args.quiet,
                       record_euroc=Path(args.record_euroc) if args.record_euroc else None)
    print(json.dumps({k: summary[k] for k in ("scenario", "sim_time_s", "realtime_factor",
                                              "landed", "landing_error_m",
                                              "touchdown_speed_mps")}, indent=None))
    if args.meshcat and sys.stdin.isatty():
        # The server lives as long as the process: keep it for the user to look around.
        print(f"Meshcat still serving at {meshcat.web_url()} (the recording is under "
              "Animations); press Enter to exit.", file=sys.stderr)
        try:
            input()
        except EOFError:
            pass
    return 0
