"""Camera rendering cost: ms per rendered frame of each camera (the textured world, along the
search lawnmower; wall time and the process's CPU time, which a loaded machine inflates less),
and the real-time factor of the default scenario with every camera
synchronous against the down camera rendered asynchronously (`RgbdSensorAsync` on a worker
thread, `output_delay` = 1/60 s), measured in the same run."""

import contextlib
import os
import tempfile
import time
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw

from vioquad_drake.bench import timing_stats
from vioquad_drake.core.paths import DEFAULT_SCENARIO


def lawnmower_poses(n: int, altitude: float = 1.5):
    """Body poses spread over the search lines (x in [0, 4], y = 0..4), facing along them."""
    poses = []
    for k in range(n):
        line = k % 5
        x = (k * 0.37) % 4.0
        yaw = 0.0 if line % 2 == 0 else np.pi
        poses.append(RigidTransform(RollPitchYaw(0.0, 0.0, yaw), [x, float(line), altitude]))
    return poses


def render_times(frames: int) -> dict:
    from vioquad_drake.config.scenario import load_scenario
    from vioquad_drake.vehicle.render_rig import RenderRig
    s = load_scenario(DEFAULT_SCENARIO)
    rig = RenderRig(s.vehicle, s.world, s.pad, s.sensors)
    out = {}
    for camera in ("down", "stereo_left", "stereo_right"):
        rig.render(camera, lawnmower_poses(1)[0])       # first frame loads the textures
        wall, cpu = [], []
        for X_WB in lawnmower_poses(frames):
            start, start_cpu = time.perf_counter(), time.process_time()
            rig.render(camera, X_WB)
            wall.append(time.perf_counter() - start)
            cpu.append(time.process_time() - start_cpu)   # all threads: load-independent
        out[camera] = dict(timing_stats(wall), cpu_median=float(np.median(cpu)) * 1e3)
    return out


def scenario_rtf(duration: float, overrides) -> float:
    from vioquad_drake.config.scenario import load_scenario
    from vioquad_drake.stack.simulate import simulate
    scenario = load_scenario(DEFAULT_SCENARIO, list(overrides) + [f"duration={duration}"])
    with tempfile.TemporaryDirectory() as tmp:
        return float(simulate(scenario, Path(tmp), progress=False)["realtime_factor"])


@contextlib.contextmanager
def captured_stderr(lines: list):
    """Send file descriptor 2 to a file for the block (C++ code writes there directly) and
    append what was written to `lines`."""
    with tempfile.TemporaryFile(mode="w+b") as sink:
        saved = os.dup(2)
        os.dup2(sink.fileno(), 2)
        try:
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            lines.extend(sink.read().decode(errors="replace").splitlines())


def run(results: dict, args):
    frames = 10 if args.quick else 40
    per_camera = render_times(frames)
    results["camera_frame_ms"] = per_camera
    for camera, stats in per_camera.items():
        print(f"{'render ' + camera:28s} {stats['median']:8.1f} ms median  "
              f"{stats['p95']:6.1f} ms p95  {stats['cpu_median']:6.1f} ms CPU")
    duration = 2.0 if args.quick else 6.0
    sync = scenario_rtf(duration, ["estimator.kind=ground_truth"])
    # VTK's EGL window on the async worker thread warns "Unable to eglMakeCurrent" on every
    # frame beside the synchronous renderer, though its frames are right (tests/test_sensors.py
    # compares them with a fresh render): count the warnings instead of printing thousands.
    vtk_lines = []
    with captured_stderr(vtk_lines):
        asynchronous = scenario_rtf(duration, ["estimator.kind=ground_truth",
                                               f"sensors.down_camera.output_delay={1 / 60}"])
    egl_warnings = sum("eglMakeCurrent" in line for line in vtk_lines)
    results["camera_async_egl_warnings"] = egl_warnings
    results["camera_rtf_sync"] = sync
    results["camera_rtf_async_down"] = asynchronous
    results["camera_async_speedup"] = asynchronous / sync if sync > 0 else None
    print(f"{'rtf 3 cameras sync':28s} {sync:8.3f}x")
    print(f"{'rtf down camera async':28s} {asynchronous:8.3f}x  ({asynchronous / sync:.2f} x sync; "
          f"VTK warned eglMakeCurrent {egl_warnings} times, not shown)")
    other = [line for line in vtk_lines if line.strip() and "eglMakeCurrent" not in line
             and "Warning: In vtk" not in line and "RenderTimer" not in line]
    for line in other[:20]:                       # anything else it said is shown
        print(f"  async run: {line}")
