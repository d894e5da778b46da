"""The thesis's experiment across runs (Figures 5.4 and 5.5): several `vioquad sim` output
directories (e.g. the default FOV planner, the thesis's FOV method and no FOV) in one figure of
the pad centre's path on the image plane, one of its distance to the principal point against
time since the first landing plan, and one table of the landing metrics.
Writes DIR/image_plane.png, DIR/pixel_distance.png, DIR/compare.md and DIR/compare.json.

Example: vioquad compare out/fov out/thesis_fov out/no_fov --labels FOV "thesis FOV" "no FOV"
--out out/compare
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


def run(args) -> int:
    from vioquad_drake.campaigns.comparison import COMPARE_JSON, COMPARE_MD, compare_runs
    from vioquad_drake.config.loader import ScenarioError
    if args.labels is not None and len(args.labels) != len(args.runs):
        raise ScenarioError(f"--labels: expected {len(args.runs)} labels (one per run), "
                            f"got {len(args.labels)}")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ScenarioError(f"--out {out}: exists and is not a directory")
    comparison = compare_runs(args.runs, out, labels=args.labels)
    for note in comparison.notes:
        print(f"compare: {note}", file=sys.stderr)
    print(comparison.table)
    print(f"wrote {out}/{COMPARE_MD}, {COMPARE_JSON}"
          + "".join(f", {name}" for name in comparison.figures), file=sys.stderr)
    return 0
