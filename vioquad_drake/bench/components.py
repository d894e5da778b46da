"""Where a full-stack step's CPU goes: CPU ms per simulated second of each component of the
default scenario (sim_landing: VIO, search and land, PAMPC), flown as `vioquad sim` flies it.

How it is measured: while the diagram is built, every callback a LeafSystem of the package
declares (output port calcs, update and publish events) is wrapped by a timer, and so are the
VIO's front end (`StereoFrontEnd.process`) and back end (`VioBackend.add_keyframe`,
`observe_first`) and `Simulator.AdvanceTo`. Each timer reads the process's CPU clock
(`time.process_time`: every thread, so OpenCV's and GTSAM's worker threads count for the
component that started them) and keeps exclusive time: a callback that evaluates another
system's port (PAMPC reading the state estimate) is charged without the time the other one
took. What `AdvanceTo` spends outside every wrapped callback is Drake's C++ (the plant and its
contact, the rate loop's integrator, event dispatch, the log sinks, the cameras' rendering,
MeshcatVisualizer) and pybind's crossings; the rendering in it is estimated from the CPU time
of one frame of each camera (rendered by the same engine along the search lawnmower) times
the frames the run rendered, and the rest reported as `framework`. A second flight with the
Meshcat recording (as `--html`) and the MCAP log on gives their rows (MeshcatVisualizer's C++
as the growth of `framework`).

The timers cost a little themselves (two clock reads per callback); `calls_per_sim_s` says how
many callbacks ran, the Python overhead of ports and events in numbers.
"""

from __future__ import annotations

import collections
import contextlib
import tempfile
import time
from pathlib import Path

# Rows by the module of the system (or class) a callback belongs to; the first match counts.
COMPONENT_OF_MODULE = (
    ("vioquad_drake.estimation.vio", "vio_imu_and_glue"),
    ("vioquad_drake.estimation.pad", "pad_estimator"),
    ("vioquad_drake.control", "controller"),
    ("vioquad_drake.planning", "planner"),
    ("vioquad_drake.mission.landing_supervisor", "supervisor"),
    ("vioquad_drake.mission", "state_switch_and_override"),
    ("vioquad_drake.outputs.flight_log", "logging"),
    ("vioquad_drake.outputs.meshcat_overlay", "meshcat_overlay"),
    ("vioquad_drake.outputs.camera_frustum", "meshcat_overlay"),
    ("vioquad_drake.outputs.replay_view", "meshcat_overlay"),
    ("vioquad_drake.outputs.mcap_log", "mcap_log"),
    ("vioquad_drake.outputs", "outputs_other"),
    ("vioquad_drake.vehicle", "vehicle"),
)
# Rows split further by the module's own name (vehicle.wind_force, ...).
_BY_MODULE = ("vehicle",)
ROOT = "framework"
# LeafSystem methods whose callable arguments are callbacks Drake calls during a run.
_DECLARE_METHODS = (
    "DeclareVectorOutputPort", "DeclareAbstractOutputPort",
    "DeclarePeriodicUnrestrictedUpdateEvent", "DeclarePeriodicDiscreteUpdateEvent",
    "DeclarePeriodicPublishEvent", "DeclareInitializationPublishEvent",
    "DeclareInitializationUnrestrictedUpdateEvent", "DeclareInitializationDiscreteUpdateEvent",
    "DeclareForcedPublishEvent", "DeclareForcedDiscreteUpdateEvent",
    "DeclareForcedUnrestrictedUpdateEvent", "DeclarePerStepPublishEvent",
    "DeclarePerStepDiscreteUpdateEvent", "DeclarePerStepUnrestrictedUpdateEvent",
)


def component_of(module: str) -> str:
    for prefix, row in COMPONENT_OF_MODULE:
        if module == prefix or module.startswith(prefix + "."):
            return f"{row}.{module.rsplit('.', 1)[-1]}" if row in _BY_MODULE else row
    return module


class CpuLedger:
    """Exclusive seconds and calls per label of nested timed calls, on each of `clocks`
    (name -> monotonic seconds counter; the bench's are the main thread's and the process's
    CPU clocks)."""

    def __init__(self, clocks=None):
        self.clocks = clocks or {"thread": time.thread_time, "process": time.process_time}
        self.exclusive = {name: collections.defaultdict(float) for name in self.clocks}
        self.calls = collections.defaultdict(int)
        self._children = []          # per open call: the inclusive times of its timed callees

    def _now(self):
        return [clock() for clock in self.clocks.values()]

    def wrap(self, label: str, fn):
        children, names = self._children, list(self.clocks)
        exclusive = [self.exclusive[name] for name in names]

        def timed(*args, **kwargs):
            start = self._now()
            children.append([0.0] * len(names))
            try:
                return fn(*args, **kwargs)
            finally:
                elapsed = [b - a for a, b in zip(start, self._now())]
                inner = children.pop()
                for k, e in enumerate(elapsed):
                    exclusive[k][label] += e - inner[k]
                self.calls[label] += 1
                if children:
                    outer = children[-1]
                    for k, e in enumerate(elapsed):
                        outer[k] += e
        timed.__wrapped__ = fn
        return timed


def _patched_declare(ledger: CpuLedger, original):
    def declare(self, *args, **kwargs):
        label = component_of(type(self).__module__)
        args = [ledger.wrap(label, a) if callable(a) and not isinstance(a, type) else a
                for a in args]
        kwargs = {k: ledger.wrap(label, v) if callable(v) and not isinstance(v, type) else v
                  for k, v in kwargs.items()}
        return original(self, *args, **kwargs)
    return declare


@contextlib.contextmanager
def instrumented(ledger: CpuLedger, build_only: bool = False):
    """Within the block, systems built get timed callbacks, and the VIO's front and back end
    and Simulator.AdvanceTo are timed. Everything is restored on exit."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import LeafSystem

    from vioquad_drake.estimation.vio.stereo_front_end import StereoFrontEnd
    from vioquad_drake.estimation.vio.vio_backend import VioBackend
    patches = [(LeafSystem, name) for name in _DECLARE_METHODS if hasattr(LeafSystem, name)]
    methods = [(StereoFrontEnd, "process", "vio_front_end"),
               (StereoFrontEnd, "process_tracks", "vio_front_end"),   # measurement-level
               (VioBackend, "add_keyframe", "vio_back_end"),
               (VioBackend, "observe_first", "vio_back_end"),
               (Simulator, "AdvanceTo", ROOT)]
    methods = [m for m in methods if m[1] in m[0].__dict__]
    saved = [(cls, name, cls.__dict__[name]) for cls, name in patches] + \
            [(cls, name, cls.__dict__[name]) for cls, name, _ in methods]
    try:
        for cls, name in patches:
            setattr(cls, name, _patched_declare(ledger, cls.__dict__[name]))
        for cls, name, label in methods:
            setattr(cls, name, ledger.wrap(label, cls.__dict__[name]))
        yield ledger
    finally:
        for cls, name, original in saved:
            setattr(cls, name, original)


def frame_cpu_ms(frames: int) -> dict:
    """Median CPU ms of one rendered frame of each camera on each clock, rendered by the
    scenario's engine along the search lawnmower (bench/cameras' poses)."""
    import numpy as np

    from vioquad_drake.bench.cameras import lawnmower_poses
    from vioquad_drake.config.scenario import load_scenario
    from vioquad_drake.core.paths import DEFAULT_SCENARIO
    from vioquad_drake.vehicle.render_rig import RenderRig
    s = load_scenario(DEFAULT_SCENARIO)
    rig = RenderRig(s.vehicle, s.world, s.pad, s.sensors)
    clocks = {"thread": time.thread_time, "process": time.process_time}
    out = {name: {} for name in clocks}
    for camera in ("down", "stereo_left", "stereo_right"):
        rig.render(camera, lawnmower_poses(1)[0])       # the first frame loads the textures
        samples = {name: [] for name in clocks}
        for X_WB in lawnmower_poses(frames):
            start = {name: clock() for name, clock in clocks.items()}
            rig.render(camera, X_WB)
            for name, clock in clocks.items():
                samples[name].append(clock() - start[name])
        for name in clocks:
            out[name][camera] = 1e3 * float(np.median(samples[name]))
    return out


def fly(duration: float, overrides=(), recording: bool = False, seed: int = 0) -> dict:
    """One instrumented flight of the default scenario; CPU seconds per row, calls, the
    simulated time and the main thread's CPU time in AdvanceTo."""
    from vioquad_drake.config.scenario import load_scenario
    from vioquad_drake.core.paths import DEFAULT_SCENARIO
    from vioquad_drake.stack.simulate import simulate
    scenario = load_scenario(DEFAULT_SCENARIO, list(overrides) + [f"duration={duration}",
                                                                  f"seed={seed}"])
    ledger = CpuLedger()
    with tempfile.TemporaryDirectory() as tmp, instrumented(ledger):
        out = Path(tmp)
        meshcat = None
        if recording:
            from pydrake.geometry import Meshcat
            meshcat = Meshcat()
        summary = simulate(scenario, out, meshcat=meshcat, progress=False,
                           html=out / "replay.html" if recording else None,
                           mcap=out / "run.mcap" if recording else None)
    sensors = scenario.sensors
    fps = {"down": sensors.down_camera.fps}
    if sensors.stereo.enabled:
        fps["stereo_left"] = fps["stereo_right"] = sensors.stereo.camera.fps
    return dict(cpu_s={name: dict(v) for name, v in ledger.exclusive.items()},
                calls=dict(ledger.calls), sim_s=float(summary["sim_time_s"]), fps=fps,
                summary=summary)


def table(flight: dict, frame_ms: dict, clock: str) -> dict:
    """CPU ms per simulated second per row on `clock`, the rendering (frames rendered times
    the CPU of one frame) taken out of `framework`."""
    sim_s = flight["sim_s"]
    cpu = flight["cpu_s"][clock]
    rows = {k: 1e3 * v / sim_s for k, v in cpu.items()}
    for camera, rate in flight["fps"].items():
        rows[f"render_{camera}"] = frame_ms[clock][camera] * rate
        rows[ROOT] = rows.get(ROOT, 0.0) - rows[f"render_{camera}"]
    rows["total"] = 1e3 * sum(cpu.values()) / sim_s
    return rows


def print_table(columns: dict, calls: dict, sim_s: float) -> None:
    names = list(columns)
    keys = sorted({k for rows in columns.values() for k in rows if k != "total"},
                  key=lambda k: -max(rows.get(k, 0.0) for rows in columns.values())) + ["total"]
    print(f"{'CPU ms per simulated s':30s}" + "".join(f"{n:>16s}" for n in names)
          + f"{'calls/sim s':>12s}")
    for key in keys:
        cells = "".join(f"{columns[n].get(key, float('nan')):16.1f}" for n in names)
        print(f"  {key:28s}{cells}{calls.get(key, 0) / sim_s:12.0f}")


def run(results: dict, args):
    duration = 8.0 if args.quick else 40.0
    frame_ms = frame_cpu_ms(5 if args.quick else 20)
    flights = {"default": fly(duration)}
    if not args.quick:
        flights["html+mcap"] = fly(duration, recording=True)
    columns = {f"{name} {clock}": table(flight, frame_ms, clock)
               for name, flight in flights.items() for clock in ("thread", "process")}
    default = flights["default"]
    results["components_cpu_ms_per_sim_s"] = columns
    results["components_calls_per_sim_s"] = {
        k: v / default["sim_s"] for k, v in default["calls"].items()}
    results["components_sim_s"] = {name: f["sim_s"] for name, f in flights.items()}
    results["components_frame_cpu_ms"] = frame_ms
    print(f"{default['sim_s']:.2f} s simulated; 'thread': the main thread's CPU, 'process': "
          "all threads'")
    print_table(columns, default["calls"], default["sim_s"])
