"""Landing-plan build + solve time (bench.json's `planner_ms`), per FOV method and
number of segments, on the start that shows the weakness of (4.15)-(4.16): 1.5 m up,
0.3 m off the pad on both axes, moving away at 1 m/s (a search line passing the pad), pad yaw
1.2 rad. Each figure is the wall time of the whole `plan_landing` call (matrices, Drake
MathematicalProgram, every OSQP solve with its setup, the exact FOV check, the Drake
PiecewisePolynomials), after one warm-up call; the OSQP share is reported alongside."""

import dataclasses
import time

import numpy as np

from vioquad_drake.bench import timing_stats

PAD = np.array([4.0, 4.0, 0.0])
PAD_YAW = 1.2
START = (PAD + [-0.3, -0.3, 1.5], np.array([-1.0, 0.0, 0.0]), np.zeros(3), 0.0)
HOVER_START = (PAD + [0.3, 0.2, 1.5], np.zeros(3), np.zeros(3), 0.0)


def measure(config, camera, rest_height, start, repeats: int):
    from vioquad_drake.planning.landing_planner import plan_landing
    r0, v0, a0, yaw0 = start
    args = (r0, v0, a0, yaw0, PAD, PAD_YAW, np.zeros(3), config, camera, rest_height)
    plan_landing(0.0, *args)                       # warm-up: the structure's factorisation
    walls, osqp, plan = [], [], None
    for _ in range(repeats):
        t = time.perf_counter()
        plan = plan_landing(0.0, *args)
        walls.append(time.perf_counter() - t)
        osqp.append(plan.solve_ms)
    stats = timing_stats(walls)
    stats.update(solve_ms_median=float(np.median(osqp)), solves=plan.solves,
                 success=bool(plan.success), message=plan.message,
                 max_fov_violation_px=(plan.max_fov_violation_px if plan.success else None))
    return stats


def run(results: dict, args):
    from vioquad_drake.config.scenario import load_scenario
    from vioquad_drake.core.camera_model import CameraModel
    from vioquad_drake.core.paths import DEFAULT_SCENARIO
    from vioquad_drake.planning.search_trajectory import plan_search
    scenario = load_scenario(DEFAULT_SCENARIO)
    camera = CameraModel.from_camera_config(scenario.sensors.down_camera)
    rest_height = 0.1
    repeats = 20 if args.quick else 100
    base = dataclasses.replace(scenario.planner, fov=True, fov_method="guaranteed")
    cases = {
        "guaranteed": (base, START),
        "thesis": (dataclasses.replace(base, fov_method="thesis"), START),
        "none": (dataclasses.replace(base, fov=False), START),
        "guaranteed_m1": (dataclasses.replace(base, segments=1), START),
        "guaranteed_m4": (dataclasses.replace(base, segments=4), START),
        "guaranteed_m10": (dataclasses.replace(base, segments=10), START),
        "guaranteed_inactive": (base, HOVER_START),
    }
    out = {"start": "r0 = pad + (-0.3, -0.3, 1.5) m, v0 = (-1, 0, 0) m/s, pad yaw 1.2 rad; "
                    "inactive: hovering at pad + (0.3, 0.2, 1.5) m",
           "order": base.order, "segments": base.segments, "fov_samples": base.fov_samples}
    for key, (config, start) in cases.items():
        s = measure(config, camera, rest_height, start, repeats)
        out[key] = s
        outcome = (f"FOV violation {s['max_fov_violation_px']:.1f} px" if s["success"]
                   else f"no plan: {s['message']}")
        print(f"planner {key:22s} median {s['median']:7.2f} ms  p95 {s['p95']:7.2f} ms  "
              f"(OSQP + setup {s['solve_ms_median']:6.2f} ms, {s['solves']} solve(s), {outcome})")
    walls = []
    for _ in range(max(5, repeats // 10)):
        t = time.perf_counter()
        plan_search(0.0, [0.0, 0.0, scenario.search.altitude], scenario.search, scenario.planner)
        walls.append(time.perf_counter() - t)
    out["search"] = timing_stats(walls)
    print(f"planner {'search lawnmower':22s} median {out['search']['median']:7.2f} ms")
    results["planner_ms"] = {"median": out["guaranteed"]["median"],
                             "p95": out["guaranteed"]["p95"]}
    results["planner"] = out
