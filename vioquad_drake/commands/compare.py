"""The thesis's experiment across runs (Figures 5.4 and 5.5): several `vioquad sim` output
directories (e.g. the default FOV planner, the thesis's FOV method and no FOV) in one figure of
the pad centre's path on the image plane, one of its distance to the principal point against
time since the first landing plan, and one table of the landing metrics.
Writes DIR/image_plane.png, DIR/pixel_distance.png, DIR/compare.md and DIR/compare.json.

Example: vioquad compare out/fov out/thesis_fov out/no_fov --labels FOV "thesis FOV" "no FOV"
--out out/compare
"""

import argparse
import json
import sys
from pathlib import Path

COLUMNS = ("landed", "success", "landing_error_m", "touchdown_speed_mps", "time_to_land_s",
           "pad_in_view_fraction", "pad_pixel_dist_mean_px", "pad_pixel_dist_max_px",
           "pad_estimate_error_m", "vio_ate_rmse_m", "max_tilt_deg", "planner_solves")


def add_arguments(parser: argparse.ArgumentParser):
    parser.add_argument("runs", nargs="+", metavar="RUN_DIR",
                        help="output directories of `vioquad sim` (summary.json, log.npz, "
                             "scenario.yaml)")
    parser.add_argument("--labels", nargs="+", help="one label per run (default: scenario names)")
    parser.add_argument("--out", default="out/compare", help="output directory")


def _cell(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.3f}"
    return str(v)


def run_row(run) -> dict:
    """The table's values for one run: summary.json plus the campaign's checks."""
    from vioquad_drake.campaigns.campaign import judge, run_metrics
    metrics = run_metrics(run.summary, run.arrays, run.scenario)
    success, reasons = judge(metrics)
    return {**{k: metrics.get(k) for k in COLUMNS if k != "success"}, "success": success,
            "reasons": reasons}


def run(args) -> int:
    from vioquad_drake.config.loader import ScenarioError
    from vioquad_drake.outputs.thesis_figures import (IMAGE_PLANE_PNG, PIXEL_DISTANCE_PNG,
                                              landing_image_track, load_run, plot_image_plane,
                                              plot_pixel_distance, scenario_fov_box)
    if args.labels is not None and len(args.labels) != len(args.runs):
        raise ScenarioError(f"--labels: expected {len(args.runs)} labels (one per run), "
                            f"got {len(args.labels)}")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ScenarioError(f"--out {out}: exists and is not a directory")
    runs = [load_run(d) for d in args.runs]
    labels = args.labels or [r.scenario.name for r in runs]
    tracks, rows = [], []
    for label, r in zip(labels, runs):
        track = landing_image_track(r.arrays, r.camera)
        if track is None:
            print(f"compare: {r.path} has no landing phase: in the table, not in the figures",
                  file=sys.stderr)
        else:
            tracks.append((label, track))
        rows.append({"label": label, "run_dir": str(r.path), "scenario": r.scenario.name,
                     **run_row(r)})
    out.mkdir(parents=True, exist_ok=True)
    if tracks:
        intrinsics = runs[0].camera.intrinsics
        if any(r.camera.intrinsics != intrinsics for r in runs):
            print("compare: the runs' down cameras differ; the figures use the first's image",
                  file=sys.stderr)
        # One FOV box only when every run with FOV constraints has the same one.
        boxes = {scenario_fov_box(r.scenario, r.camera.intrinsics) for r in runs} - {None}
        plot_image_plane(tracks, intrinsics, out / IMAGE_PLANE_PNG,
                         fov_box=boxes.pop() if len(boxes) == 1 else None)
        plot_pixel_distance(tracks, intrinsics, out / PIXEL_DISTANCE_PNG)
    head = ["run"] + list(COLUMNS)
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in rows:
        lines.append("| " + " | ".join([row["label"]] + [_cell(row[c]) for c in COLUMNS]) + " |")
    table = "\n".join(lines) + "\n"
    (out / "compare.md").write_text(table)
    (out / "compare.json").write_text(json.dumps({"runs": rows}, indent=2) + "\n")
    print(table)
    print(f"wrote {out}/compare.md, compare.json" + (f", {IMAGE_PLANE_PNG}, {PIXEL_DISTANCE_PNG}"
                                                      if tracks else ""), file=sys.stderr)
    return 0
