"""Measure, on this machine: one landing plan (build + solve), one controller step, one VIO
frame, one AprilTag frame, and the real-time factor of the default scenario with full
perception and with ground-truth state. Prints a table and writes bench.json. Benchmarks
measure; they never pass or fail."""

import argparse


def add_arguments(parser: argparse.ArgumentParser):
    parser.add_argument("--out", default="bench.json", help="where to write bench.json")
    parser.add_argument("--only", action="append", default=[],
                        help="run only parts whose module name contains this (repeatable)")
    parser.add_argument("--quick", action="store_true", help="fewer repetitions")


def run(args) -> int:
    from vioquad_drake.bench.suite import new_results, run_parts, write_results
    results = new_results()
    print(f"machine: {results['machine']}")
    run_parts(results, args, only=args.only)
    write_results(args.out, results)
    print(f"wrote {args.out}")
    return 0
