"""Benchmark parts of `vioquad bench`. Each module in PARTS has `run(results, args)` that adds
its figures to the results dict (the layout of bench.json in docs/DESIGN.md) and prints a line per
figure. Parts never assert: they measure."""

PARTS = [
    "vioquad_drake.bench.planner",
    "vioquad_drake.bench.controller",
    "vioquad_drake.bench.realtime",
    "vioquad_drake.bench.cameras",
    "vioquad_drake.bench.vio",
    "vioquad_drake.bench.apriltag",
    "vioquad_drake.bench.campaign",
]


def timing_stats(samples_s) -> dict:
    """Median and p95 (and p99, n) of wall times given in seconds, in milliseconds."""
    import numpy as np
    ms = np.asarray(samples_s, dtype=float) * 1e3
    return {"median": float(np.median(ms)), "p95": float(np.percentile(ms, 95)),
            "p99": float(np.percentile(ms, 99)), "n": int(len(ms))}
