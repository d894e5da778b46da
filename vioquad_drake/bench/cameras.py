"""Camera rendering cost, RenderEngineGl against RenderEngineVtk: ms per rendered frame of
each camera (the textured world, along the search lawnmower), wall time and CPU time (the
process's, all threads, plus the Xvfb server's: load inflates it less), with llvmpipe's
thread count fixed (LP_NUM_THREADS = 1 and 2). Each thread count runs in a child process of
its own (llvmpipe reads the variable once), both engines in that same process; GL only where
a display can be had (vehicle/render_engine.py). Then the real-time factor and CPU per
simulated second of the default scenario with the chosen engine, every camera synchronous
against asynchronous (`RgbdSensorAsync`, output_delay 1/60 s: with GL every camera, with VTK
the down camera only), measured in the same run."""

import contextlib
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw

from vioquad_drake.bench import timing_stats
from vioquad_drake.core.paths import DEFAULT_SCENARIO

CAMERAS = ("down", "stereo_left", "stereo_right")
THREADS = (1, 2)
ASYNC_DELAY = 1.0 / 60.0


def lawnmower_poses(n: int, altitude: float = 1.5):
    """Body poses spread over the search lines (x in [0, 4], y = 0..4), facing along them."""
    poses = []
    for k in range(n):
        line = k % 5
        x = (k * 0.37) % 4.0
        yaw = 0.0 if line % 2 == 0 else np.pi
        poses.append(RigidTransform(RollPitchYaw(0.0, 0.0, yaw), [x, float(line), altitude]))
    return poses


def server_cpu_s() -> float:
    """CPU seconds of the Xvfb this process started (0 without one)."""
    from vioquad_drake.vehicle.render_engine import _process
    if _process.xvfb is None:
        return 0.0
    fields = Path(f"/proc/{_process.xvfb.pid}/stat").read_text().rsplit(") ", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def render_times(frames: int, engine: str) -> dict:
    """camera -> {median, p95 (wall ms), cpu_median (ms)} for one engine in this process."""
    from vioquad_drake.config.scenario import load_scenario
    from vioquad_drake.vehicle.render_rig import RenderRig
    s = load_scenario(DEFAULT_SCENARIO, [f"sensors.render_engine={engine}"])
    rig = RenderRig(s.vehicle, s.world, s.pad, s.sensors)
    out = {}
    for camera in CAMERAS:
        rig.render(camera, lawnmower_poses(1)[0])       # first frame loads the textures
        wall, cpu = [], []
        for X_WB in lawnmower_poses(frames):
            start, start_cpu = time.perf_counter(), time.process_time() + server_cpu_s()
            rig.render(camera, X_WB)
            wall.append(time.perf_counter() - start)
            cpu.append(time.process_time() + server_cpu_s() - start_cpu)
        out[camera] = dict(timing_stats(wall), cpu_median=float(np.median(cpu)) * 1e3)
    return out


def engines_here() -> list:
    """The engines this process can render with: GL first where a display can be had."""
    from vioquad_drake.vehicle.render_engine import find_display
    return (["gl"] if find_display() is not None else []) + ["vtk"]


def child_render_times(frames: int) -> dict:
    """Both engines in this process: engine -> camera -> stats."""
    return {engine: render_times(frames, engine) for engine in engines_here()}


def run_child(function: str, arguments: list, env: dict) -> dict:
    """`function(*arguments)` of this module in a fresh Python process; its JSON result."""
    code = (f"import json, sys\nfrom vioquad_drake.bench import cameras\n"
            f"result = cameras.{function}(*{arguments!r})\n"
            f"sys.stdout.write('\\nRESULT ' + json.dumps(result) + '\\n')\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=env)
    for line in done.stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[len("RESULT "):])
    raise RuntimeError(f"bench child {function} failed:\n{done.stderr[-3000:]}")


def with_threads(threads: int) -> dict:
    return {**os.environ, "LP_NUM_THREADS": str(threads)}


def scenario_cost(duration: float, overrides, path: str | None = None) -> dict:
    """Real-time factor and CPU seconds per simulated second (this process and its Xvfb) of
    simulating the scenario at `path` (default: the default scenario) for `duration`, built
    and initialised first (not counted), and the engine that rendered."""
    import resource

    from pydrake.common import RandomGenerator
    from pydrake.systems.analysis import Simulator

    from vioquad_drake.config.scenario import load_scenario
    from vioquad_drake.stack.build import build_diagram
    scenario = load_scenario(path or DEFAULT_SCENARIO, list(overrides))
    built = build_diagram(scenario)
    simulator = Simulator(built.diagram)
    built.diagram.SetRandomContext(simulator.get_mutable_context(),
                                   RandomGenerator(scenario.seed))
    simulator.Initialize()

    def cpu_s() -> float:
        usage = resource.getrusage(resource.RUSAGE_SELF)
        return usage.ru_utime + usage.ru_stime + server_cpu_s()

    cpu0, wall0 = cpu_s(), time.perf_counter()
    simulator.AdvanceTo(duration)
    wall, cpu = time.perf_counter() - wall0, cpu_s() - cpu0
    return {"rtf": duration / wall, "cpu_per_sim_s": cpu / duration,
            "engine": getattr(built.systems["vehicle"], "render_engine", None)}


def async_overrides(engine: str) -> list:
    cameras = ["down_camera", "stereo.camera"] if engine == "gl" else ["down_camera"]
    return [f"sensors.{c}.output_delay={ASYNC_DELAY}" for c in cameras]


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


def print_frames(per_threads: dict) -> None:
    for threads, engines in per_threads.items():
        for camera in CAMERAS:
            cells = []
            for engine, cams in engines.items():
                stats = cams[camera]
                cells.append(f"{engine} {stats['median']:6.1f} wall {stats['cpu_median']:6.1f} "
                             "CPU ms")
            line = f"render {camera:13s} LP={threads}  " + "   ".join(cells)
            if "gl" in engines:
                gl, vtk = engines["gl"][camera], engines["vtk"][camera]
                line += (f"   gl/vtk wall {gl['median'] / vtk['median']:.2f} "
                         f"CPU {gl['cpu_median'] / vtk['cpu_median']:.2f}")
            print(line)


def run(results: dict, args):
    frames = 10 if args.quick else 40
    per_threads = {str(t): run_child("child_render_times", [frames], with_threads(t))
                   for t in THREADS}
    results["camera_frame_ms"] = per_threads
    print_frames(per_threads)
    duration = 2.0 if args.quick else 6.0
    base = ["estimator.kind=ground_truth"]
    sync = run_child("scenario_cost", [duration, base], dict(os.environ))
    engine = sync["engine"]
    vtk_lines = []
    with captured_stderr(vtk_lines):     # VTK's async EGL window warns on every frame
        asynchronous = run_child("scenario_cost", [duration, base + async_overrides(engine)],
                                 dict(os.environ))
    egl_warnings = sum("eglMakeCurrent" in line for line in vtk_lines)
    results.update(camera_engine=engine, camera_rtf_sync=sync["rtf"],
                   camera_rtf_async=asynchronous["rtf"],
                   camera_cpu_per_sim_s_sync=sync["cpu_per_sim_s"],
                   camera_cpu_per_sim_s_async=asynchronous["cpu_per_sim_s"],
                   camera_async_cameras="all" if engine == "gl" else "down",
                   camera_async_speedup=(asynchronous["rtf"] / sync["rtf"]
                                         if sync["rtf"] > 0 else None),
                   camera_async_egl_warnings=egl_warnings)
    print(f"{'rtf cameras sync':28s} {sync['rtf']:8.3f}x  {sync['cpu_per_sim_s']:.2f} CPU-s per "
          f"sim s ({engine})")
    print(f"{'rtf cameras async':28s} {asynchronous['rtf']:8.3f}x  "
          f"{asynchronous['cpu_per_sim_s']:.2f} CPU-s per sim s "
          f"({results['camera_async_cameras']} async; {asynchronous['rtf'] / sync['rtf']:.2f} x "
          f"sync{f'; VTK warned eglMakeCurrent {egl_warnings} times' if egl_warnings else ''})")
    other = [line for line in vtk_lines if line.strip() and "eglMakeCurrent" not in line
             and "Warning: In vtk" not in line and "RenderTimer" not in line
             and not line.startswith("rendering:")]
    for line in other[:20]:                       # anything else it said is shown
        print(f"  async run: {line}")
