"""Monte Carlo of randomised landings: N runs of a scenario, each with its own start position
(near the take-off point), pad pose inside the search area, wind (steady + gust level) and
sensor-noise seed, all drawn from --seed and written as scenario overrides, so that every run
can be flown again alone (its record holds the `vioquad sim ... --set ...` line).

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
import json
import sys
import time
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
    parser.add_argument("--wind-max", type=float, default=0.2,
                        help="steady horizontal wind force up to this, N")
    parser.add_argument("--gust-max", type=float, default=0.3,
                        help="wind gust RMS force up to this, N")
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
                             gust_max=args.gust_max)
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


def campaign_config(args, kind: str) -> dict:
    return {"kind": kind, "scenario": str(Path(args.scenario).resolve()), "runs": args.runs,
            "seed": args.seed, "overrides": list(args.overrides),
            "randomisation": vars(randomisation(args)), "timeout_s": args.timeout or None}


def execute_campaign(args, specs, label: str, run_fn=None) -> tuple:
    """Run what is not yet in DIR/results.jsonl; returns (all records of `specs`, timing)."""
    from vioquad_drake.campaigns.campaign import RESULTS_JSONL, ResultStore
    from vioquad_drake.campaigns.executors import make_backend
    from vioquad_drake.config.loader import ScenarioError
    out = Path(args.out)
    try:
        backend = make_backend(args.backend, args.jobs, args.address)
    except ValueError as e:
        raise ScenarioError(str(e))
    store = ResultStore(out / RESULTS_JSONL)
    with store.lock():
        return _execute_locked(args, specs, label, run_fn, store, backend)


def _execute_locked(args, specs, label, run_fn, store, backend):
    from vioquad_drake.campaigns.campaign import pending_specs
    from vioquad_drake.campaigns.executors import CampaignProgress, run_campaign, simulate_run
    done = store.load()
    todo = pending_specs(specs, done, retry_failed=args.retry_failed)
    skipped = len(specs) - len(todo)
    if skipped and not args.quiet:
        print(f"{label}: resuming, {skipped} of {len(specs)} runs already in "
              f"{store.path}", file=sys.stderr)
    progress = CampaignProgress(len(specs), already_done=skipped, enabled=not args.quiet,
                                label=label)
    start = time.perf_counter()
    try:
        new = run_campaign(todo, backend, run_fn or simulate_run, store=store, progress=progress)
    except KeyboardInterrupt:
        progress.close()
        print(f"{label}: interrupted; {len(store.load())} runs are in {store.path}: run the "
              "same command again to resume", file=sys.stderr)
        raise
    progress.close()
    elapsed = time.perf_counter() - start
    records = store.load()
    keys = {s.key for s in specs}
    timing = {"backend": args.backend, "jobs": args.jobs, "elapsed_s": elapsed,
              "new_runs": len(new),
              "runs_per_minute": 60.0 * len(new) / elapsed if new and elapsed > 0 else None}
    return [records[k] for k in sorted(keys) if k in records], timing


def run(args, run_fn=None) -> int:
    from vioquad_drake.campaigns.campaign import aggregate, metrics_table, plan_runs, runs_table
    check_args(args)
    out = Path(args.out)
    specs = plan_runs(args.scenario, args.runs, args.seed, randomisation(args), out,
                      base_overrides=args.overrides, timeout_s=args.timeout or None)
    records, timing = execute_campaign(args, specs, "mc", run_fn=run_fn)
    agg = aggregate(records)
    title = f"vioquad mc {Path(args.scenario).name}: {args.runs} runs, seed {args.seed}"
    table = metrics_table(agg, title)
    out.mkdir(parents=True, exist_ok=True)
    (out / "mc.md").write_text(table + "\n" + runs_table(records))
    (out / "mc.json").write_text(json.dumps(
        {"campaign": campaign_config(args, "mc"), "aggregates": agg, "timing": timing,
         "runs": records}, indent=2) + "\n")
    print(table)
    print(f"wrote {out / 'mc.json'} and {out / 'mc.md'}", file=sys.stderr)
    return 0
