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


# ---- two campaigns of the same draws side by side ------------------------------------------

CAMPAIGN_METRICS = ("landing_error_m", "pad_estimate_error_m", "vio_ate_rmse_m")


def bootstrap_median_difference(a, b, resamples: int = 10000, seed: int = 0,
                                level: float = 0.95) -> tuple:
    """median(b) - median(a) and its percentile bootstrap interval, resampling the pairs
    (a[i], b[i]) together (the same draw flown two ways)."""
    import numpy as np
    a, b = np.asarray(a, float), np.asarray(b, float)
    if a.shape != b.shape or not len(a):
        raise ValueError(f"paired samples: got {a.shape} and {b.shape}")
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(a), size=(resamples, len(a)))
    diffs = np.median(b[idx], axis=1) - np.median(a[idx], axis=1)
    tail = 100.0 * (1.0 - level) / 2.0
    return (float(np.median(b) - np.median(a)), float(np.percentile(diffs, tail)),
            float(np.percentile(diffs, 100.0 - tail)))


def paired_metric(records_a: dict, records_b: dict, name: str) -> tuple:
    """The metric's values in the runs both campaigns completed with it (by run key, so by
    draw), in key order."""
    import math
    keys = sorted(set(records_a) & set(records_b))
    pairs = []
    for k in keys:
        va = records_a[k].get("metrics", {}).get(name)
        vb = records_b[k].get("metrics", {}).get(name)
        if (records_a[k].get("status") == "ok" and records_b[k].get("status") == "ok"
                and va is not None and vb is not None and math.isfinite(va)
                and math.isfinite(vb)):
            pairs.append((k, va, vb))
    return ([p[0] for p in pairs], [p[1] for p in pairs], [p[2] for p in pairs])


def compare_campaigns(dir_a, dir_b, labels=("A", "B"), metrics=CAMPAIGN_METRICS,
                      resamples: int = 10000) -> dict:
    """Two `vioquad mc` directories of the same draws (same scenario, seed and runs, e.g.
    rendered and measurement-level sensors): per metric the paired runs' medians and p95 and
    the bootstrap interval of the difference of medians (B - A), plus each campaign's success
    count; {"rows": [...], "table": markdown}."""
    import numpy as np

    from vioquad_drake.campaigns.campaign import RESULTS_JSONL, ResultStore
    records = [ResultStore(Path(d) / RESULTS_JSONL).load() for d in (dir_a, dir_b)]
    rows = []
    for name in metrics:
        keys, a, b = paired_metric(records[0], records[1], name)
        row = {"metric": name, "n": len(keys)}
        if keys:
            d, lo, hi = bootstrap_median_difference(a, b, resamples)
            row.update(median_a=float(np.median(a)), p95_a=float(np.percentile(a, 95)),
                       median_b=float(np.median(b)), p95_b=float(np.percentile(b, 95)),
                       median_diff=d, ci95=[lo, hi])
        rows.append(row)
    success = [sum(1 for r in recs.values() if r.get("status") == "ok" and r.get("success"))
               for recs in records]
    la, lb = labels
    lines = [f"| metric | n | {la} median | {la} p95 | {lb} median | {lb} p95 | "
             f"median {lb} - {la} [95% CI] |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        if not r["n"]:
            lines.append(f"| {r['metric']} | 0 | - | - | - | - | - |")
            continue
        lines.append(f"| {r['metric']} | {r['n']} | {r['median_a']:.3f} | {r['p95_a']:.3f} | "
                     f"{r['median_b']:.3f} | {r['p95_b']:.3f} | {r['median_diff']:+.3f} "
                     f"[{r['ci95'][0]:+.3f}, {r['ci95'][1]:+.3f}] |")
    lines.append(f"\nsuccesses: {la} {success[0]}/{len(records[0])}, "
                 f"{lb} {success[1]}/{len(records[1])}")
    return {"rows": rows, "success": success, "table": "\n".join(lines) + "\n"}
