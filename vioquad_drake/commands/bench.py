"""Measure, on this machine: one landing plan (build + solve), one controller step, one VIO
frame, one AprilTag frame, and the real-time factor of the default scenario with full
perception and with ground-truth state. Prints a table and writes bench.json. Benchmarks
measure; they never pass or fail."""

import argparse
import importlib
import json
import platform
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser):
    parser.add_argument("--out", default="bench.json", help="where to write bench.json")
    parser.add_argument("--only", action="append", default=[],
                        help="run only parts whose module name contains this (repeatable)")
    parser.add_argument("--quick", action="store_true", help="fewer repetitions")


def machine_description() -> str:
    import os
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


def run(args) -> int:
    from vioquad_drake.bench import PARTS
    results = {"planner_ms": None, "controller_step_ms": None, "vio_frame_ms": None,
               "apriltag_frame_ms": None, "rtf_full": None, "rtf_ground_truth": None,
               "machine": machine_description()}
    print(f"machine: {results['machine']}")
    for name in PARTS:
        if args.only and not any(o in name for o in args.only):
            continue
        importlib.import_module(name).run(results, args)
    Path(args.out).write_text(json.dumps(results, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0
