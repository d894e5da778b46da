"""Parameter sweep: the cartesian grid of `--param key=v1,v2,...` scenario overrides (values
parsed as YAML, as `--set`; commas inside [...] stay), --runs randomised runs per cell, on the
local process pool or Ray, exactly as `vioquad mc` (same randomisation, records, resume).
Run i of every cell draws the same start, pad pose, wind and seed, so cells differ by their
parameters, not by luck. A key `randomisation.<name>` sweeps what the campaign draws
instead of a scenario key: `randomisation.wind_speed=0,2,4` flies every cell's runs at that
mean wind speed, at the headings the runs draw (the landing envelope in wind);
`randomisation.faults.<range>` sweeps a fault campaign's draws (`--faults`, as `vioquad mc`):
`randomisation.faults.kinds=none,imu_bias_step,camera` gives each cell one kind, run i drawing
the same bias time, directions and sizes in every cell. (A scenario key `faults.<field>` sweeps
a fixed fault, as any key.) Writes
DIR/sweep.json (cells with aggregates, and every run), DIR/sweep.md (one row per cell: success,
landed-safely and crash rates, landing error, ...),
DIR/sweep_<metric>.png (success rate, landing error p95, pad-in-view fraction against the
first swept key, a line per value of the others) and DIR/sweep_overview.png (the first two
side by side).

Example: vioquad sweep diagrams/sim_landing_gt.yaml --param controller.pampc.w_perception=0,100
--param planner.fov=true,false --runs 10 --jobs 2

The wind envelope: vioquad sweep sim_landing --param randomisation.wind_speed=0,2,4,6,8
--param vehicle.wind.turbulence.sigma=0.5,1.5 --turbulence none --pad-margin 0 --runs 5
"""

import argparse
import sys
from pathlib import Path

from vioquad_drake.commands.mc import (add_campaign_arguments, campaign_settings, check_args,
                                       execute_campaign)


def add_arguments(parser: argparse.ArgumentParser):
    parser.add_argument("scenario", help="scenario YAML or packaged scenario's name")
    parser.add_argument("--param", action="append", default=[], metavar="KEY=V1,V2,...",
                        help="a swept scenario key and its values (repeatable: the grid is "
                             "their cartesian product)")
    add_campaign_arguments(parser, "out/sweep")


def run(args, run_fn=None) -> int:
    from vioquad_drake.campaigns.campaign_dir import SWEEP_JSON, SWEEP_MD, write_sweep_outputs
    from vioquad_drake.campaigns.sweep import grid, parse_params
    check_args(args)
    params = parse_params(args.param)
    cells = grid(params)
    out = Path(args.out)
    settings = campaign_settings(args)
    specs = settings.plan(out, cells=[o for _, o in cells])
    records, timing = execute_campaign(args, settings, specs, "sweep", run_fn=run_fn)
    table, plots = write_sweep_outputs(out, settings, params, cells, records, timing)
    print(table)
    print(f"wrote {out / SWEEP_JSON}, {out / SWEEP_MD} and {len(plots)} plots", file=sys.stderr)
    return 0
