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
The table also gives the landed-safely rate (touched down at <= 0.5 m/s, <= 30 deg tilt, and
ended upright on the ground, on the pad or not) and the crash rate (touchdown > 1.0 m/s, > 60
deg tilt, flipped, or the ground met outside a descent): campaigns/outcomes.py.

Fault campaigns: `--faults KIND[,KIND]` draws a fault per run, its kind uniformly among the
KINDs ("none", "imu_bias_step", "camera" = dropped frames + motion blur + image noise, or atoms
joined by "+", e.g. "imu_bias_step+camera"), its sizes uniformly on the ranges of
--bias-time, --gyro-step, --accel-step, --dropped-frames, --motion-blur and --image-noise
(campaigns/fault_draws.py), written as `faults.*` overrides; mc.md breaks the rates down by
kind. Off by default: without --faults a campaign draws exactly what it drew before.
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
    faults = parser.add_argument_group(
        "fault campaigns", "a fault per run (off without --faults); a range is LO,HI, uniform; "
        "a single number is 0..MAX for a size")
    faults.add_argument("--faults", metavar="KIND[,KIND]",
                        help="fault kinds drawn uniformly per run: none, imu_bias_step, camera "
                             "(dropped_frames+motion_blur+image_noise), or atoms joined by +, "
                             "e.g. none,imu_bias_step,camera,imu_bias_step+camera")
    faults.add_argument("--bias-time", metavar="T0,T1", help="IMU bias step time, s of "
                        "simulated time (default 5,20; a single value: exactly then)")
    faults.add_argument("--gyro-step", metavar="[LO,]MAX",
                        help="gyro bias step magnitude, rad/s, random direction (default 0.03)")
    faults.add_argument("--accel-step", metavar="[LO,]MAX", help="accelerometer bias step "
                        "magnitude, m/s^2, random direction (default 0.15)")
    faults.add_argument("--dropped-frames", metavar="[LO,]MAX",
                        help="faults.dropped_frame_fraction (default 0.3)")
    faults.add_argument("--motion-blur", metavar="[LO,]MAX",
                        help="faults.motion_blur_px, px (default 2)")
    faults.add_argument("--image-noise", metavar="[LO,]MAX",
                        help="faults.image_noise_std, grey levels (default 3)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


FAULT_RANGE_FLAGS = (("bias_time", "--bias-time"), ("gyro_step", "--gyro-step"),
                     ("accel_step", "--accel-step"), ("dropped_frames", "--dropped-frames"),
                     ("motion_blur", "--motion-blur"), ("image_noise", "--image-noise"))


def fault_ranges(args):
    """The FaultRanges of --faults and the range flags (None without --faults)."""
    from vioquad_drake.campaigns.fault_draws import FaultRanges
    from vioquad_drake.config.loader import ScenarioError
    given = {name: getattr(args, name) for name, _ in FAULT_RANGE_FLAGS
             if getattr(args, name, None) is not None}
    if not getattr(args, "faults", None):
        if given:
            flag = dict(FAULT_RANGE_FLAGS)[next(iter(given))]
            raise ScenarioError(f"{flag}: only with --faults KIND[,KIND]")
        return None
    ranges = {}
    for name, flag in FAULT_RANGE_FLAGS:
        if name not in given:
            continue
        try:
            values = [float(v) for v in given[name].split(",")]
        except ValueError:
            raise ScenarioError(f"{flag} {given[name]!r}: expected a number or LO,HI") from None
        if len(values) not in (1, 2):
            raise ScenarioError(f"{flag} {given[name]!r}: expected a number or LO,HI")
        ranges[name] = values[0] if len(values) == 1 else tuple(values)
    try:
        return FaultRanges(kinds=tuple(k.strip() for k in args.faults.split(",")), **ranges)
    except ValueError as e:
        flag = next((f for n, f in FAULT_RANGE_FLAGS if f"faults {n}:" in str(e)), "--faults")
        raise ScenarioError(f"{flag}: {e}") from None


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
                             turbulence=tuple(t.strip() for t in args.turbulence.split(",")),
                             faults=fault_ranges(args))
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
