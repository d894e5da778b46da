"""The thesis's experiment across runs (Figures 5.4 and 5.5), as `vioquad compare` writes it:
several `vioquad sim` output directories in one figure of the pad centre's path on the image
plane, one of its distance to the principal point against time since the first landing plan,
and one table of the landing metrics with the campaign's success rule, as
DIR/image_plane.png, DIR/pixel_distance.png, DIR/compare.md and DIR/compare.json."""

import dataclasses
import json
from pathlib import Path

from vioquad_drake.campaigns.campaign import judge, run_metrics
from vioquad_drake.outputs.thesis_figures import (IMAGE_PLANE_PNG, PIXEL_DISTANCE_PNG,
                                                  landing_image_track, load_run, plot_image_plane,
                                                  plot_pixel_distance, scenario_fov_box)

COLUMNS = ("landed", "success", "landing_error_m", "touchdown_speed_mps", "time_to_land_s",
           "pad_in_view_fraction", "pad_pixel_dist_mean_px", "pad_pixel_dist_max_px",
           "pad_estimate_error_m", "vio_ate_rmse_m", "max_tilt_deg", "planner_solves")
COMPARE_MD, COMPARE_JSON = "compare.md", "compare.json"


@dataclasses.dataclass
class Comparison:
    rows: list            # one dict per run: label, run_dir, scenario, COLUMNS, reasons
    table: str            # compare.md
    figures: list         # the figure files written (none when no run has a landing phase)
    notes: list           # what a reader of the figures should know, one line each


def table_cell(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.3f}"
    return str(v)


def run_row(run) -> dict:
    """The table's values for one run: summary.json plus the campaign's checks."""
    metrics = run_metrics(run.summary, run.arrays, run.scenario)
    success, reasons = judge(metrics)
    return {**{k: metrics.get(k) for k in COLUMNS if k != "success"}, "success": success,
            "reasons": reasons}


def markdown_table(rows) -> str:
    head = ["run"] + list(COLUMNS)
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in rows:
        lines.append("| " + " | ".join([row["label"]] + [table_cell(row[c]) for c in COLUMNS])
                     + " |")
    return "\n".join(lines) + "\n"


def compare_runs(run_dirs, out_dir, labels=None) -> Comparison:
    """Read the run directories, write the figures and the table into `out_dir`. `labels`: one
    per run (default: the runs' scenario names)."""
    out = Path(out_dir)
    runs = [load_run(d) for d in run_dirs]
    labels = labels or [r.scenario.name for r in runs]
    tracks, rows, notes, figures = [], [], [], []
    for label, r in zip(labels, runs):
        track = landing_image_track(r.arrays, r.camera)
        if track is None:
            notes.append(f"{r.path} has no landing phase: in the table, not in the figures")
        else:
            tracks.append((label, track))
        rows.append({"label": label, "run_dir": str(r.path), "scenario": r.scenario.name,
                     **run_row(r)})
    out.mkdir(parents=True, exist_ok=True)
    if tracks:
        intrinsics = runs[0].camera.intrinsics
        if any(r.camera.intrinsics != intrinsics for r in runs):
            notes.append("the runs' down cameras differ; the figures use the first's image")
        # One FOV box only when every run with FOV constraints has the same one.
        boxes = {scenario_fov_box(r.scenario, r.camera.intrinsics) for r in runs} - {None}
        plot_image_plane(tracks, intrinsics, out / IMAGE_PLANE_PNG,
                         fov_box=boxes.pop() if len(boxes) == 1 else None)
        plot_pixel_distance(tracks, intrinsics, out / PIXEL_DISTANCE_PNG)
        figures = [IMAGE_PLANE_PNG, PIXEL_DISTANCE_PNG]
    table = markdown_table(rows)
    (out / COMPARE_MD).write_text(table)
    (out / COMPARE_JSON).write_text(json.dumps({"runs": rows}, indent=2) + "\n")
    return Comparison(rows=rows, table=table, figures=figures, notes=notes)
