"""Benchmark parts of `vioquad bench`. Each module in PARTS has `run(results, args)` that adds
its figures to the results dict (the layout of bench.json in docs/DESIGN.md) and prints a line per
figure. Parts never assert: they measure."""

# In core since `vioquad vio`'s report, below the benchmarks, uses it too.
from vioquad_drake.core.timing_stats import timing_stats

__all__ = ["PARTS", "timing_stats"]

PARTS = [
    "vioquad_drake.bench.planner",
    "vioquad_drake.bench.controller",
    "vioquad_drake.bench.realtime",
    "vioquad_drake.bench.cameras",
    "vioquad_drake.bench.vio",
    "vioquad_drake.bench.apriltag",
    "vioquad_drake.bench.campaign",
    "vioquad_drake.bench.components",
    "vioquad_drake.bench.pampc_iterations",
    "vioquad_drake.bench.wind_hover",
]
