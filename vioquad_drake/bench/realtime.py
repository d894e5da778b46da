"""Real-time factor of whole scenarios: the default (full perception) and ground-truth state."""

import tempfile
import time
from pathlib import Path

from vioquad_drake.core.paths import DIAGRAMS_DIR


def measure_rtf(scenario_path: Path, duration: float, overrides=()) -> float:
    from vioquad_drake.config.scenario import load_scenario
    from vioquad_drake.stack.simulate import simulate
    scenario = load_scenario(scenario_path, list(overrides) + [f"duration={duration}"])
    with tempfile.TemporaryDirectory() as tmp:
        summary = simulate(scenario, Path(tmp), progress=False)
    return float(summary["realtime_factor"])


def run(results: dict, args):
    duration = 10.0 if args.quick else 30.0
    cases = {
        "rtf_hover": (DIAGRAMS_DIR / "hover.yaml", []),
        "rtf_full": (DIAGRAMS_DIR / "sim_landing.yaml", []),
        "rtf_ground_truth": (DIAGRAMS_DIR / "sim_landing.yaml", ["estimator.kind=ground_truth"]),
    }
    for key, (path, overrides) in cases.items():
        start = time.perf_counter()
        rtf = measure_rtf(path, duration, overrides)
        results[key] = rtf
        print(f"{key:28s} {rtf:8.2f}x   ({duration:.0f} s simulated, "
              f"{time.perf_counter() - start:.1f} s wall)")
