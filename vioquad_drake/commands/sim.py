"""Build a scenario's diagram and simulate it with Drake's Simulator.

Writes DIR/summary.json (every key of docs/DESIGN.md), DIR/log.npz (time series of true state,
estimate, control, reference and mode), DIR/flight.png, DIR/scenario.yaml (the scenario as
flown, overrides applied), with --html a self-contained Meshcat replay and with --mcap an
MCAP log for Foxglove. Progress goes to stderr when it is a terminal. The run stops at
--duration, or 2 s after the mission ends (landed or aborted).
"""

import argparse
import json
import sys
from pathlib import Path

from vioquad_drake.core.paths import DEFAULT_SCENARIO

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
    parser.add_argument("--mcap", metavar="FILE",
                        help="also write the run as MCAP for Foxglove: poses, images, tags, "
                             "plans, MPC horizon, events and signals (outputs/mcap_log.py)")


def load(args):
    from vioquad_drake.config.scenario import load_scenario
    overrides = list(args.overrides)
    if args.seed is not None:
        overrides.append(f"seed={args.seed}")
    if args.duration is not None:
        overrides.append(f"duration={args.duration}")
    return load_scenario(args.scenario, overrides)


def show_progress(args) -> bool:
    """Progress lines only for a person watching: not --quiet, and stderr is a terminal."""
    return not args.quiet and sys.stderr.isatty()


def check_output_dir(out: Path):
    from vioquad_drake.config.loader import ScenarioError
    if out.exists() and not out.is_dir():
        raise ScenarioError(f"--out {out}: exists and is not a directory")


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
    from vioquad_drake.stack.simulate import simulate
    summary = simulate(scenario, out, meshcat=meshcat,
                       html=Path(args.html) if args.html else None,
                       realtime_rate=rate, progress=show_progress(args),
                       record_euroc=Path(args.record_euroc) if args.record_euroc else None,
                       mcap=Path(args.mcap) if args.mcap else None)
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
