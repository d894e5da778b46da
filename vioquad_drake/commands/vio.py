"""Run GtsamVio offline over a EuRoC ASL folder (ours from `vioquad sim --record-euroc`, or a
real EuRoC MAV sequence) and write the trajectory in the TUM format (`timestamp tx ty tz qx
qy qz qw`, the body frame in W, one pose per processed stereo frame; timestamps in seconds as
in the dataset's nanosecond stamps). Where the dataset has ground truth, prints the ATE RMSE
after SE(3) (Umeyama) alignment, the unaligned ATE, final and yaw drift, and the RPE.

The estimator is the one the LeafSystem runs, with the scenario's `estimator.vio` settings
(`--scenario`, `--set estimator.vio.KEY=VALUE`) and the dataset's IMU noise (imu0/sensor.yaml).
It initialises at rest: the sequence must start with the platform still for
`estimator.vio.init_duration_s`. W is the ground truth's frame when there is one (start pose
from it), or the pose given by --start (x, y, z, yaw of the body), otherwise the origin with
zero yaw. `--scenario RUN/scenario.yaml --scenario-sensors --start ...` (the scenario's start)
replays a flight recorded with `vioquad sim --record-euroc` exactly as GtsamVio flew it; the
dataset's own calibration is stored with 9 significant digits, enough to differ in the end.
"""

import argparse
import json
import sys
import time
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser):
    parser.add_argument("dataset",
                        help="EuRoC ASL folder (containing mav0/, or cam0/, cam1/, imu0/)")
    parser.add_argument("--out", default="traj.txt", help="TUM trajectory (default: traj.txt)")
    parser.add_argument("--scenario", help="take estimator.vio from this scenario (YAML or "
                        "packaged name)")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE", help="override a scenario key, e.g. "
                        "estimator.vio.smoother_lag_s=3")
    parser.add_argument("--drop-fraction", type=float, default=0.0,
                        help="skip this fraction of the stereo frames at random "
                        "(a robustness test)")
    parser.add_argument("--seed", type=int, default=0, help="seed of --drop-fraction")
    parser.add_argument("--imu-only", action="store_true",
                        help="initialise, then propagate the IMU alone (no vision)")
    parser.add_argument("--no-ground-truth-start", action="store_true",
                        help="start at the origin with zero yaw even if there is ground truth")
    parser.add_argument("--start", metavar="X,Y,Z,YAW",
                        help="the body's pose at initialisation in W (as a scenario gives it)")
    parser.add_argument("--scenario-sensors", action="store_true",
                        help="with --scenario: its stereo pair and IMU noise instead of the "
                        "dataset's calibration (replays a recorded simulation exactly)")
    parser.add_argument("--json", metavar="FILE", help="also write the metrics and timings as JSON")
    parser.add_argument("--quiet", action="store_true", help="no progress on stderr")


def run(args) -> int:
    import numpy as np

    from vioquad_drake.bench import timing_stats
    from vioquad_drake.estimation.vio.euroc_dataset import EurocDataset, EurocError
    from vioquad_drake.config.scenario import load_scenario, scenario_from_text
    from vioquad_drake.config.loader import ScenarioError
    from vioquad_drake.estimation.vio.vio_estimator import VioParams
    from vioquad_drake.estimation.vio.trajectory_metrics import write_tum
    from vioquad_drake.estimation.vio.offline_runner import evaluate_against_ground_truth, run_dataset

    if not 0.0 <= args.drop_fraction < 1.0:
        raise ScenarioError("--drop-fraction: expected a value in [0, 1), got "
                            f"{args.drop_fraction}")
    scenario = (load_scenario(args.scenario, args.overrides) if args.scenario
                else scenario_from_text("{}", args.overrides))
    try:
        dataset = EurocDataset(args.dataset)
    except EurocError as e:
        raise ScenarioError(f"dataset {e}") from None
    rig = None
    if args.scenario_sensors:
        if not args.scenario:
            raise ScenarioError("--scenario-sensors: needs --scenario (the run's scenario.yaml)")
        from vioquad_drake.estimation.vio.gtsam_vio import stereo_rig_from_scenario
        rig = stereo_rig_from_scenario(scenario.sensors.stereo)
    params = VioParams.from_scenario(scenario.estimator.vio,
                                     scenario.sensors.imu if args.scenario_sensors else None,
                                     vision=not args.imu_only)
    start = None
    if args.start:
        try:
            x, y, z, yaw = (float(v) for v in args.start.split(","))
        except ValueError:
            raise ScenarioError(f"--start: expected X,Y,Z,YAW (4 numbers), got '{args.start}'") \
                from None
        start = ([x, y, z], yaw)

    last = [0.0]

    def progress(t, n):
        now = time.perf_counter()
        if not args.quiet and now - last[0] >= 1.0:
            last[0] = now
            print(f"\rvio t = {t:7.2f} s", end="", file=sys.stderr, flush=True)
    result = run_dataset(args.dataset, params, drop_fraction=args.drop_fraction,
                         drop_seed=args.seed,
                         use_ground_truth_start=not args.no_ground_truth_start,
                         initial_pose=start, rig=rig,
                         progress=progress, dataset=dataset)
    if not args.quiet:
        print(file=sys.stderr)
    if len(result.t) == 0:
        print("error: the estimator never initialised (the sequence must start at rest for "
              f"{params.init.duration_s} s)", file=sys.stderr)
        return 1
    stamps_s = result.stamps_ns * 1e-9
    write_tum(args.out, stamps_s, result.states[:, 0:3], result.states[:, 6:10])
    report = {"dataset": str(args.dataset), "poses": int(len(result.t)),
              "initialised_at_s": result.t_initialised, "keyframes": result.keyframes,
              "resets": result.resets, "healthy_fraction": float(np.mean(result.healthy)),
              "frontend_ms": timing_stats(result.frontend_ms * 1e-3),
              "backend_ms": timing_stats(result.backend_ms * 1e-3)
              if len(result.backend_ms) else None}
    print(f"wrote {args.out}: {len(result.t)} poses, initialised at {result.t_initialised:.2f} s, "
          f"{result.keyframes} keyframes, {result.resets} resets")
    print(f"front end {report['frontend_ms']['median']:.1f} ms median "
          f"({report['frontend_ms']['p95']:.1f} p95) per frame", end="")
    print(f", back end {report['backend_ms']['median']:.1f} ms median "
          f"({report['backend_ms']['p95']:.1f} p95) per keyframe" if report["backend_ms"] else "")
    metrics = evaluate_against_ground_truth(dataset, result)
    if metrics is not None:
        report["metrics"] = metrics
        print(f"ATE RMSE {metrics['ate_rmse_m']:.4f} m (SE3-aligned), "
              f"{metrics['ate_rmse_unaligned_m']:.4f} m unaligned; final drift "
              f"{metrics['final_drift_m']:.3f} m = {100 * metrics['final_drift_fraction']:.2f} % "
              f"of {metrics['distance_m']:.1f} m; yaw drift {metrics['yaw_drift_deg']:.2f} deg")
        if "rpe_trans_rmse_m" in metrics:
            print(f"RPE over {metrics['rpe_delta_s']:.1f} s: {metrics['rpe_trans_rmse_m']:.4f} m, "
                  f"{metrics['rpe_rot_rmse_deg']:.3f} deg (RMSE)")
    else:
        print("no ground truth: no ATE / RPE")
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=2) + "\n")
    return 0
