"""Monte Carlo of randomised landings: N runs of a scenario, each with its own start position
(near the take-off point), pad pose inside the search area, wind (mean speed, heading and
turbulence intensity) and sensor-noise seed, all drawn from --seed and written as scenario
overrides, so that every run can be flown again alone (its record holds the `vioquad sim ...
--set ...` line).

Runs go to a local process pool (--jobs workers, the default) or to Ray (--backend ray, a
local instance or --address of a cluster; `pip install '.[ray]'`). Each run writes
DIR/runs/rNNNN/ (summary.json, log.npz, figures; no HTML). Records stream to
DIR/results.jsonl as runs finish; running the same command again resumes (finished runs are
skipped). At the end: DIR/mc.json (records + aggregates) and DIR/mc.md (the table: success
rate, landing error mean/p95, touchdown speed, time to land, pad-in-view fraction, ...).
A run succeeds when it ends disarmed on the pad with landing error <= 0.10 m, touchdown speed
<= 0.5 m/s, no tilt above 45 deg after take-off, within min(mission.time_limit, duration).
"""

import argparse
import sys
from pathlib import Path

from vioquad_drake.core.paths import DEFAULT_SCENARIO


def add_campaign_arguments(parser: argparse.ArgumentParser, default_out: str):
    parser.add_argument("--runs", type=int, default=10, help="randomised runs (per sweep cell)")
    parser.add_argument("--jobs", type=int, default=None,
                        help="parallel runs (local: worker processes; ray: tasks in flight and "
                             "the local instance's CPUs) (default: every CPU of this machine, "
                             "or of the Ray cluster)")
    parser.add_argument("--seed", type=int, default=0, help="campaign seed (default 0)")
    parser.add_argument("--out", default=default_out,
                        help=f"output directory (default {default_out})")
    parser.add_argument("--backend", choices=("local", "ray"), default="local")
    parser.add_argument("--address", help="Ray cluster address (e.g. ray://host:10001 or "
                        "auto); without it a local Ray instance")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE", help="override a scenario key in every run (wins "
                        "over the randomised values)")
    parser.add_argument("--timeout", type=float, default=1800.0,
                        help="seconds of wall time per run before it is recorded as timed out "
                             "(default 1800; 0: none)")
    parser.add_argument("--retry-failed", action="store_true",
                        help="on resume, run again the runs recorded as errors or timeouts")
    parser.add_argument("--start-radius", type=float, default=0.3,
                        help="start uniform within this radius of the take-off point, m")
    parser.add_argument("--pad-margin", type=float, default=0.5,
                        help="pad centre at least this far inside the search area, m")
    parser.add_argument("--no-pad-yaw", action="store_true", help="keep the scenario's pad yaw")
    parser.add_argument("--wind-max", type=float, default=5.0,
                        help="mean horizontal wind speed up to this (any heading), m/s")
    parser.add_argument("--wind-speed", type=float, default=None,
                        help="mean horizontal wind speed exactly this (any heading), m/s; "
                             "overrides --wind-max")
    parser.add_argument("--turbulence", default="light",
                        help="Dryden intensities drawn per run, comma-separated among none, "
                             "light, moderate, severe (MIL-F-8785C W20 15, 30, 45 kt)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def add_arguments(parser: argparse.ArgumentParser):
    parser.add_argument("scenario", nargs="?", default=str(DEFAULT_SCENARIO),
                        help="scenario YAML or packaged scenario's name (default: sim_landing)")
    add_campaign_arguments(parser, "out/mc")


def randomisation(args):
    from vioquad_drake.campaigns.campaign import Randomisation
    from vioquad_drake.config.loader import ScenarioError
    try:
        return Randomisation(start_radius=args.start_radius, pad_margin=args.pad_margin,
                             pad_yaw=not args.no_pad_yaw, wind_max=args.wind_max,
                             wind_speed=args.wind_speed,
                             turbulence=tuple(t.strip() for t in args.turbulence.split(",")))
    except ValueError as e:
        raise ScenarioError(str(e))


def check_args(args):
    from vioquad_drake.config.loader import ScenarioError
    if args.runs < 1:
        raise ScenarioError(f"--runs: expected >= 1, got {args.runs}")
    if args.jobs is not None and args.jobs < 1:
        raise ScenarioError(f"--jobs: expected >= 1, got {args.jobs}")
    if args.address and args.backend != "ray":
        raise ScenarioError("--address: only with --backend ray")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ScenarioError(f"--out {out}: exists and is not a directory")


def campaign_settings(args):
    """The CampaignSettings the arguments give (checked by check_args first)."""
    from vioquad_drake.campaigns.campaign_dir import CampaignSettings
    return CampaignSettings(scenario=args.scenario, runs=args.runs, seed=args.seed,
                            randomisation=randomisation(args), overrides=tuple(args.overrides),
                            timeout_s=args.timeout or None, backend=args.backend,
                            jobs=args.jobs, address=args.address)


def execute_campaign(args, settings, specs, label: str, run_fn=None) -> tuple:
    """Run what is not yet in DIR/results.jsonl; returns (all records of `specs`, timing)."""
    from vioquad_drake.campaigns.campaign_dir import open_campaign
    from vioquad_drake.campaigns.executors import CampaignProgress, simulate_run
    from vioquad_drake.commands.sim import show_progress
    from vioquad_drake.config.loader import ScenarioError
    try:
        backend = settings.make_backend()
    except ValueError as e:
        raise ScenarioError(str(e))
    with open_campaign(args.out, settings, specs, retry_failed=args.retry_failed) as campaign:
        if campaign.skipped and not args.quiet:
            print(f"{label}: resuming, {campaign.skipped} of {len(specs)} runs already in "
                  f"{campaign.results_path}", file=sys.stderr)
        progress = CampaignProgress(len(specs), already_done=campaign.skipped,
                                    enabled=show_progress(args), label=label)
        try:
            records, timing = campaign.run(backend, run_fn or simulate_run, progress=progress)
        except KeyboardInterrupt:
            progress.close()
            print(f"{label}: interrupted; {campaign.stored_runs()} runs are in "
                  f"{campaign.results_path}: run the same command again to resume",
                  file=sys.stderr)
            raise
        progress.close()
    return records, timing


def run(args, run_fn=None) -> int:
    from vioquad_drake.campaigns.campaign_dir import MC_JSON, MC_MD, write_mc_outputs
    check_args(args)
    out = Path(args.out)
    settings = campaign_settings(args)
    specs = settings.plan(out)
    records, timing = execute_campaign(args, settings, specs, "mc", run_fn=run_fn)
    table = write_mc_outputs(out, settings, records, timing)
    print(table)
    print(f"wrote {out / MC_JSON} and {out / MC_MD}", file=sys.stderr)
    return 0
