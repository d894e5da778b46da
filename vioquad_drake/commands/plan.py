"""One landing plan: the FOV-constrained min-snap QP from a start state to the pad, sampled at
100 Hz into a CSV (docs/DESIGN.md's columns: position and derivatives of the body origin, q_WB, body
rates and thrust from differential flatness, and the pad centre projected into the down camera
at the planned pose). The duration comes from the time-allocation heuristic unless --duration
is given; the camera, the planner settings and the vehicle's rest height from --scenario.
Prints the build + solve time and the largest FOV violation along the plan. Exit 1 when no
plan could be made (an infeasible start is reported, not an error)."""

import argparse
import sys
from pathlib import Path

from vioquad_drake.core.paths import DEFAULT_SCENARIO


def add_arguments(parser: argparse.ArgumentParser):
    parser.add_argument("--start", required=True, metavar="x,y,z[,vx,vy,vz[,ax,ay,az]]",
                        help="start position, optionally velocity and acceleration (W, SI)")
    parser.add_argument("--pad", required=True, metavar="x,y,z,yaw",
                        help="pad centre (m) and yaw (rad) in W")
    parser.add_argument("--yaw", type=float, default=0.0, help="start yaw, rad (default 0)")
    parser.add_argument("--duration", type=float, help="plan duration, s (default: time allocation)")
    parser.add_argument("--fov", action=argparse.BooleanOptionalAction, default=None,
                        help="FOV constraints on or off (default: the scenario's, on)")
    parser.add_argument("--fov-method",
                        choices=("certified", "certified_image", "sampled", "thesis"),
                        help="FOV constraint method (default: the scenario's, certified)")
    parser.add_argument("--out", default="plan.csv", help="CSV to write (default plan.csv)")
    parser.add_argument("--scenario", default=str(DEFAULT_SCENARIO),
                        help="scenario (YAML or packaged name) for camera, planner and "
                             "vehicle (default sim_landing)")


def parse_numbers(flag: str, text: str, counts, expected: str):
    """Comma-separated floats; ScenarioError naming the flag otherwise."""
    import numpy as np

    from vioquad_drake.config.loader import ScenarioError
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = None
    if values is None or len(values) not in counts or not np.all(np.isfinite(values)):
        raise ScenarioError(f"{flag}: expected {expected}, got {text!r}")
    return values


def run(args) -> int:
    import numpy as np

    from vioquad_drake.config.loader import ScenarioError
    from vioquad_drake.config.scenario import load_scenario
    from vioquad_drake.outputs.plan_table import (SAMPLE_RATE_HZ, plan_for_scenario, plan_table,
                                                  write_plan_csv)

    start = parse_numbers("--start", args.start, (3, 6, 9),
                          "x,y,z[,vx,vy,vz[,ax,ay,az]] (3, 6 or 9 numbers)")
    pad = parse_numbers("--pad", args.pad, (4,), "x,y,z,yaw (4 numbers)")
    if args.duration is not None and not (np.isfinite(args.duration) and args.duration > 0):
        raise ScenarioError(f"--duration: expected a time > 0 s, got {args.duration}")
    if not np.isfinite(args.yaw):
        raise ScenarioError(f"--yaw: expected a finite angle in rad, got {args.yaw}")
    out = Path(args.out)
    if out.is_dir():
        raise ScenarioError(f"--out: expected a file path, {out} is a directory")
    scenario = load_scenario(args.scenario)
    plan, camera = plan_for_scenario(scenario, start, args.yaw, pad[0:3], pad[3],
                                     duration=args.duration, fov=args.fov,
                                     fov_method=args.fov_method)
    print(f"method: {plan.method}   duration: {plan.duration:.3f} s "
          f"(thesis t_dur {plan.t_dur:.3f} s)")
    print(f"build + solve: {plan.build_ms + plan.solve_ms:.2f} ms "
          f"({plan.solves} OSQP solve(s); whole call {plan.total_ms:.2f} ms)")
    if not plan.success:
        print(f"no plan: {plan.message}", file=sys.stderr)
        return 1
    print(f"largest FOV violation along the plan: {plan.max_fov_violation_px:.2f} px "
          f"(pad centre outside the image border; 0 = always inside)")
    print(plan.message)
    table = plan_table(plan, camera, pad[0:3])
    write_plan_csv(out, table)
    print(f"wrote {out} ({len(table)} rows at {SAMPLE_RATE_HZ:.0f} Hz)")
    return 0
