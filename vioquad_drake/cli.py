"""`vioquad`: one entry point, a subcommand per task (docs/DESIGN.md, "Command line").

Each subcommand lives in `vioquad_drake/commands/<name>.py` with `add_arguments(parser)` and
`run(args) -> int`; heavy imports stay inside `run` so that `vioquad --help` is quick.
A bad scenario or argument prints one `error: ...` line and exits with 2; a run that fails
(no heartbeat, a camera that does not open, ...) prints one and exits with 1.
"""

import argparse
import importlib
import importlib.metadata
import os
import sys

# One BLAS thread unless the user asked for more, set before numpy loads OpenBLAS. On a
# 2-core machine its threads spin through the small products and factorisations the
# planner uses: the planner bench's CPU time at p95 went from 21.8 to 13.0 ms (cone) and from
# 14.0 to 7.6 ms (sampled), with the wall time unchanged. The campaign workers already did this.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

# name -> (module, one-line help). A command is listed here once its module exists.
COMMANDS = {
    "sim": ("vioquad_drake.commands.sim", "build and simulate a scenario's diagram"),
    "bench": ("vioquad_drake.commands.bench", "measure planner, controller, VIO, AprilTag and real-time factors"),
    "plan": ("vioquad_drake.commands.plan", "one FOV-constrained landing plan to plan.csv"),
    "vio": ("vioquad_drake.commands.vio", "run the VIO offline over a EuRoC folder; TUM trajectory, ATE/RPE"),
    "fly": ("vioquad_drake.commands.fly", "fly a scenario's diagram against a flight controller over MAVLink"),
    "mc": ("vioquad_drake.commands.mc", "Monte Carlo of randomised landings (local pool or Ray); mc.json and a table"),
    "sweep": ("vioquad_drake.commands.sweep", "parameter sweep: a grid of overrides x randomised runs; sweep.json, table, plots"),
    "compare": ("vioquad_drake.commands.compare", "several runs in the thesis's figures 5.4/5.5 and one table"),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="vioquad", description="Vision-based quadcopter landing on Drake: simulate, "
        "plan, estimate, benchmark and fly.")
    parser.add_argument("--version", action="version",
                        version=f"%(prog)s {importlib.metadata.version('vioquad_drake')}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name, (module_name, help_text) in COMMANDS.items():
        module = importlib.import_module(module_name)
        p = sub.add_parser(name, help=help_text, description=module.__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        module.add_arguments(p)
        p.set_defaults(_module=module)
    return parser


def main(argv=None) -> int:
    from vioquad_drake.config.loader import ScenarioError
    from vioquad_drake.core.errors import VioquadError
    args = build_parser().parse_args(argv)
    try:
        code = args._module.run(args)
    except ScenarioError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except VioquadError as e:      # valid input, failed run (link, device, solver, data)
        print(f"error: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    return 0 if code is None else int(code)


if __name__ == "__main__":
    sys.exit(main())
