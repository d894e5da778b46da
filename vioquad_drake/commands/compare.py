"""The thesis's experiment across runs (Figures 5.4 and 5.5): several `vioquad sim` output
directories (e.g. the default FOV planner, the thesis's FOV method and no FOV) in one figure of
the pad centre's path on the image plane, one of its distance to the principal point against
time since the first landing plan, and one table of the landing metrics.
Writes DIR/image_plane.png, DIR/pixel_distance.png, DIR/compare.md and DIR/compare.json.

Example: vioquad compare out/fov out/thesis_fov out/no_fov --labels FOV "thesis FOV" "no FOV"
--out out/compare

With --campaigns: two `vioquad mc` directories of the same draws (same scenario, seed and runs,
e.g. rendered and measurement-level sensors): per metric the paired runs' medians and p95 and a
bootstrap 95 % interval of the difference of medians, as DIR/campaigns.md and
DIR/campaigns.json.
Example: vioquad compare --campaigns out/mc_rendered out/mc_measurement --labels rendered
measurement --out out/compare
"""

import argparse
import sys
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser):
    parser.add_argument("runs", nargs="+", metavar="RUN_DIR",
                        help="output directories of `vioquad sim` (summary.json, log.npz, "
                             "scenario.yaml)")
    parser.add_argument("--labels", nargs="+", help="one label per run (default: scenario names)")
    parser.add_argument("--out", default="out/compare", help="output directory")
    parser.add_argument("--campaigns", action="store_true",
                        help="the two directories are `vioquad mc` campaigns of the same draws")


def run(args) -> int:
    from vioquad_drake.campaigns.comparison import COMPARE_JSON, COMPARE_MD, compare_runs
    from vioquad_drake.config.loader import ScenarioError
    if args.labels is not None and len(args.labels) != len(args.runs):
        raise ScenarioError(f"--labels: expected {len(args.runs)} labels (one per run), "
                            f"got {len(args.labels)}")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ScenarioError(f"--out {out}: exists and is not a directory")
    if args.campaigns:
        return _campaigns(args, out)
    comparison = compare_runs(args.runs, out, labels=args.labels)
    for note in comparison.notes:
        print(f"compare: {note}", file=sys.stderr)
    print(comparison.table)
    print(f"wrote {out}/{COMPARE_MD}, {COMPARE_JSON}"
          + "".join(f", {name}" for name in comparison.figures), file=sys.stderr)
    return 0


def _campaigns(args, out: Path) -> int:
    import json

    from vioquad_drake.campaigns.campaign import RESULTS_JSONL
    from vioquad_drake.campaigns.comparison import compare_campaigns
    from vioquad_drake.config.loader import ScenarioError
    if len(args.runs) != 2:
        raise ScenarioError(f"--campaigns: expected two campaign directories, got {len(args.runs)}")
    for d in args.runs:
        if not (Path(d) / RESULTS_JSONL).is_file():
            raise ScenarioError(f"--campaigns: {d} has no {RESULTS_JSONL} (not a `vioquad mc` "
                                "directory)")
    labels = tuple(args.labels) if args.labels else tuple(Path(d).name for d in args.runs)
    result = compare_campaigns(*args.runs, labels=labels)
    out.mkdir(parents=True, exist_ok=True)
    (out / "campaigns.md").write_text(result["table"])
    (out / "campaigns.json").write_text(json.dumps({k: result[k] for k in ("rows", "success")},
                                                   indent=1))
    print(result["table"])
    print(f"wrote {out}/campaigns.md, campaigns.json", file=sys.stderr)
    return 0
