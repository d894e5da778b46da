"""Real-time factor of whole scenarios: the default (full perception) and ground-truth state,
with the render engine `auto` chooses (RenderEngineGl where a display can be had) and, beside
it in the same bench run, VTK only (`rtf_full_vtk`, what a machine without a display gets).
Each run is a fresh process (the VTK figure then renders through EGL, as without a display)
and reports its CPU seconds per simulated second too (load inflates them less than wall
time), and each camera's render CPU ms per simulated second: its fps times its CPU ms per
frame (bench/cameras.py's, at LP_NUM_THREADS = 1, when that part ran first)."""

import os
import time

from vioquad_drake.core.paths import DIAGRAMS_DIR


def measure_rtf(scenario_path, duration: float, overrides=()) -> dict:
    """rtf, cpu_per_sim_s and engine of one run in a fresh process."""
    from vioquad_drake.bench.cameras import run_child
    return run_child("scenario_cost", [duration, list(overrides), str(scenario_path)],
                     dict(os.environ))


def camera_render_cpu(results: dict, engine: str, sensors) -> dict | None:
    """camera -> render CPU ms per simulated second (fps x CPU ms per frame), from the
    camera part's per-frame figures at one llvmpipe thread."""
    from vioquad_drake.bench.cameras import run_child, with_threads
    if engine not in (results.get("camera_frame_ms") or {}).get("1", {}):
        # bench/cameras.py has not run (it comes later, or --only): measure here
        measured = run_child("child_render_times", [10], with_threads(1))
        results.setdefault("camera_frame_ms", {}).setdefault("1", {}).update(measured)
    frames = results["camera_frame_ms"]["1"].get(engine)
    if not frames:
        return None
    fps = {"down": sensors.down_camera.fps, "stereo_left": sensors.stereo.camera.fps,
           "stereo_right": sensors.stereo.camera.fps}
    return {camera: fps[camera] * stats["cpu_median"] for camera, stats in frames.items()}


def run(results: dict, args):
    from vioquad_drake.config.scenario import load_scenario
    duration = 10.0 if args.quick else 30.0
    landing = DIAGRAMS_DIR / "sim_landing.yaml"
    cases = {
        "rtf_hover": (DIAGRAMS_DIR / "hover.yaml", []),
        "rtf_full": (landing, ["sensors.render_engine=auto"]),
        "rtf_full_vtk": (landing, ["sensors.render_engine=vtk"]),
        "rtf_ground_truth": (landing, ["estimator.kind=ground_truth"]),
    }
    for key, (path, overrides) in cases.items():
        start = time.perf_counter()
        figures = measure_rtf(path, duration, overrides)
        results[key] = figures["rtf"]
        results[f"{key}_cpu_per_sim_s"] = figures["cpu_per_sim_s"]
        results[f"{key}_engine"] = figures["engine"]
        print(f"{key:28s} {figures['rtf']:8.2f}x   {figures['cpu_per_sim_s']:5.2f} CPU-s per sim "
              f"s  ({figures['engine']}; {duration:.0f} s simulated, "
              f"{time.perf_counter() - start:.1f} s wall)")
    if results.get("rtf_full_vtk"):
        print(f"{'rtf_full / rtf_full_vtk':28s} {results['rtf_full'] / results['rtf_full_vtk']:8.2f}"
              f"   CPU per sim s {results['rtf_full_cpu_per_sim_s']:.2f} / "
              f"{results['rtf_full_vtk_cpu_per_sim_s']:.2f}")
    sensors = load_scenario(landing).sensors
    for key in ("rtf_full", "rtf_full_vtk"):
        per_camera = camera_render_cpu(results, results[f"{key}_engine"] or "vtk", sensors)
        results[f"{key}_render_cpu_ms_per_sim_s"] = per_camera
        if per_camera:
            cells = "  ".join(f"{c} {v:6.0f}" for c, v in per_camera.items())
            print(f"{key + ' render CPU ms/sim s':28s} {cells}  "
                  f"(total {sum(per_camera.values()):.0f})")
