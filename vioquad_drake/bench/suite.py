"""The whole of `vioquad bench`: bench.json's keys, the machine it ran on, the parts of PARTS a
run selects (each adds its figures to the results and prints them) and the file itself."""

import importlib
import json
import os
import platform
from pathlib import Path

from vioquad_drake.bench import PARTS

# Always in bench.json: a part that was not run (--only) leaves its key null.
HEADLINE_KEYS = ("planner_ms", "controller_step_ms", "vio_frame_ms", "apriltag_frame_ms",
                 "rtf_full", "rtf_full_vtk", "rtf_ground_truth")


def machine_description() -> str:
    """CPU model, cores, OS and Python of this machine, in one line."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, {platform.system()} {platform.release()}, " \
           f"Python {platform.python_version()}"


def new_results() -> dict:
    """bench.json before any part has run."""
    return {**{key: None for key in HEADLINE_KEYS}, "machine": machine_description()}


def selected_parts(only=()) -> list:
    """The modules of PARTS whose own name (after "vioquad_drake.bench.") contains one of
    `only` (all of them without it)."""
    return [name for name in PARTS
            if not only or any(o in name.rsplit(".", 1)[-1] for o in only)]


def run_parts(results: dict, args, only=()) -> None:
    """Run the selected parts in order; `args` carries their options (`quick`)."""
    for name in selected_parts(only):
        importlib.import_module(name).run(results, args)


def write_results(path, results: dict) -> None:
    Path(path).write_text(json.dumps(results, indent=2) + "\n")
