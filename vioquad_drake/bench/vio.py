"""GtsamVio's cost per stereo frame, measured inside the running diagram: diagrams/vio_flight.yaml
(rest, take-off, the waypoint search on VIO with rendered stereo and the noisy IMU) simulated
for 10 s (--quick) or 25 s. Reports the front end per frame, the back end per keyframe and
their sum per frame (`vio_frame_ms`, bench.json's key), median and p95."""

import time

import numpy as np

from vioquad_drake.bench import timing_stats
from vioquad_drake.core.paths import DIAGRAMS_DIR


def measure(duration: float, scenario_path=DIAGRAMS_DIR / "vio_flight.yaml"):
    """(estimator, sim wall time): the VIO estimator (from the run's Context) after `duration`
    s of its flight."""
    from pydrake.common import RandomGenerator
    from pydrake.systems.analysis import Simulator

    from vioquad_drake.config.scenario import load_scenario
    from vioquad_drake.stack.build import build_diagram
    scenario = load_scenario(scenario_path, [f"duration={duration}"])
    built = build_diagram(scenario)
    simulator = Simulator(built.diagram)
    context = simulator.get_mutable_context()
    built.diagram.SetRandomContext(context, RandomGenerator(scenario.seed))
    simulator.Initialize()
    start = time.perf_counter()
    simulator.AdvanceTo(duration)
    wall = time.perf_counter() - start
    vio = built.systems["vio"]
    return vio.estimator(vio.GetMyContextFromRoot(context)), wall


def run(results: dict, args):
    duration = 10.0 if args.quick else 25.0
    est, wall = measure(duration)
    front = np.asarray(est.frontend_ms) * 1e-3
    back = np.asarray(est.backend_ms) * 1e-3
    total = np.asarray(est.frame_ms) * 1e-3
    results["vio_frame_ms"] = timing_stats(total)
    results["vio_frontend_ms"] = timing_stats(front)
    results["vio_backend_ms"] = timing_stats(back) if len(back) else None
    results["vio_keyframe_fraction"] = float(len(back) / max(len(total), 1))
    for key in ("vio_frame_ms", "vio_frontend_ms", "vio_backend_ms"):
        r = results[key]
        if r is not None:
            print(f"{key:28s} {r['median']:8.2f} ms median {r['p95']:8.2f} ms p95   (n={r['n']})")
    print(f"{'vio_keyframe_fraction':28s} {results['vio_keyframe_fraction']:8.2f}   "
          f"({duration:.0f} s of vio_flight.yaml, {wall:.1f} s wall)")
