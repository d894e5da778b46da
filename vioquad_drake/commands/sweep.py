"""Parameter sweep: the cartesian grid of `--param key=v1,v2,...` scenario overrides (values
parsed as YAML, as `--set`; commas inside [...] stay), --runs randomised runs per cell, on the
local process pool or Ray, exactly as `vioquad mc` (same randomisation, records, resume).
Run i of every cell draws the same start, pad pose, wind and seed, so cells differ by their
parameters, not by luck. Writes DIR/sweep.json (cells with aggregates, and every run),
DIR/sweep.md (one row per cell) and DIR/sweep_<metric>.png (success rate, landing error p95,
pad-in-view fraction against the first swept key, a line per value of the others).

Example: vioquad sweep diagrams/sim_landing_gt.yaml --param controller.pampc.w_perception=0,100
--param planner.fov=true,false --runs 10 --jobs 2
"""

import argparse
import json
import sys
from pathlib import Path

from vioquad_drake.commands.mc import (add_campaign_arguments, campaign_config, check_args,
                                       execute_campaign, randomisation)


def add_arguments(parser: argparse.ArgumentParser):
    parser.add_argument("scenario", help="scenario YAML or packaged scenario's name")
    parser.add_argument("--param", action="append", default=[], metavar="KEY=V1,V2,...",
                        help="a swept scenario key and its values (repeatable: the grid is "
                             "their cartesian product)")
    add_campaign_arguments(parser, "out/sweep")


def run(args, run_fn=None) -> int:
    from vioquad_drake.campaigns.campaign import aggregate, plan_runs
    from vioquad_drake.campaigns.sweep import grid, parse_params, plot_sweep, sweep_table
    check_args(args)
    params = parse_params(args.param)
    cells = grid(params)
    out = Path(args.out)
    specs = plan_runs(args.scenario, args.runs, args.seed, randomisation(args), out,
                      base_overrides=args.overrides, cells=[o for _, o in cells],
                      timeout_s=args.timeout or None)
    records, timing = execute_campaign(args, specs, "sweep", run_fn=run_fn)
    by_cell = {}
    for r in records:
        by_cell.setdefault(r["cell"], []).append(r)
    cell_results = [{"cell": c, "values": values, "overrides": overrides,
                     "aggregates": aggregate(by_cell.get(c, []))}
                    for c, (values, overrides) in enumerate(cells)]
    out.mkdir(parents=True, exist_ok=True)
    table = sweep_table(params, cell_results)
    title = (f"## vioquad sweep {Path(args.scenario).name}: {len(cells)} cells x {args.runs} "
             f"runs, seed {args.seed}\n\n")
    (out / "sweep.md").write_text(title + table)
    plots = plot_sweep(params, cell_results, out)
    config = campaign_config(args, "sweep")
    config["params"] = [{"key": k, "values": v} for k, v in params]
    (out / "sweep.json").write_text(json.dumps(
        {"campaign": config, "cells": cell_results, "timing": timing, "runs": records},
        indent=2) + "\n")
    print(title + table)
    print(f"wrote {out / 'sweep.json'}, {out / 'sweep.md'} and {len(plots)} plots",
          file=sys.stderr)
    return 0
