"""Run GtsamVio offline over a EuRoC ASL folder (ours from `vioquad sim --record-euroc`, or a
real EuRoC MAV sequence) and write the trajectory in the TUM format (`timestamp tx ty tz qx
qy qz qw`, the body frame in W, one pose per processed stereo frame; timestamps in seconds as
in the dataset's nanosecond stamps). Where the dataset has ground truth, prints the ATE RMSE
after SE(3) (Umeyama) alignment, after position + yaw alignment and unaligned (the report's
`vio_ate_se3_rmse_m`, `vio_ate_posyaw_rmse_m`, `vio_ate_rmse_m`, as in a run's summary.json),
final and yaw drift, and the RPE.

The estimator is the one the LeafSystem runs, with the scenario's `estimator.vio` settings
(`--scenario`, `--set estimator.vio.KEY=VALUE`) and the dataset's IMU noise (imu0/sensor.yaml).
It initialises at rest (the IMU's block means still and no image motion for
`estimator.vio.init.duration_s`, rotors running or not), or, where the sequence never rests, in
motion from its first stereo keyframes. W is the ground truth's frame when there is one (start pose
from it), or the pose given by --start (x, y, z, yaw of the body), otherwise the origin with
zero yaw. `--scenario RUN/scenario.yaml --scenario-sensors --start ...` (the scenario's start)
replays a flight recorded with `vioquad sim --record-euroc` exactly as GtsamVio flew it; the
dataset's own calibration is stored with 9 significant digits, enough to differ in the end.
"""

import argparse
import sys
import time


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
    from vioquad_drake.commands.sim import show_progress
    from vioquad_drake.config.loader import ScenarioError
    from vioquad_drake.config.scenario import load_scenario, scenario_from_text
    from vioquad_drake.estimation.vio.euroc_dataset import EurocDataset, EurocError
    from vioquad_drake.estimation.vio.offline_runner import run_dataset
    from vioquad_drake.outputs.offline_vio import (offline_vio_report, offline_vio_settings,
                                                   write_report, write_trajectory)

    if not 0.0 <= args.drop_fraction < 1.0:
        raise ScenarioError("--drop-fraction: expected a value in [0, 1), got "
                            f"{args.drop_fraction}")
    scenario = (load_scenario(args.scenario, args.overrides) if args.scenario
                else scenario_from_text("{}", args.overrides))
    try:
        dataset = EurocDataset(args.dataset)
    except EurocError as e:
        raise ScenarioError(f"dataset {e}") from None
    if args.scenario_sensors and not args.scenario:
        raise ScenarioError("--scenario-sensors: needs --scenario (the run's scenario.yaml)")
    params, rig = offline_vio_settings(scenario, scenario_sensors=args.scenario_sensors,
                                       imu_only=args.imu_only)
    start = None
    if args.start:
        try:
            x, y, z, yaw = (float(v) for v in args.start.split(","))
        except ValueError:
            raise ScenarioError(f"--start: expected X,Y,Z,YAW (4 numbers), got '{args.start}'") \
                from None
        start = ([x, y, z], yaw)

    shown = show_progress(args)
    last = [0.0]

    def progress(t, n):
        now = time.perf_counter()
        if now - last[0] >= 1.0:
            last[0] = now
            print(f"\rvio t = {t:7.2f} s", end="", file=sys.stderr, flush=True)
    result = run_dataset(args.dataset, params, drop_fraction=args.drop_fraction,
                         drop_seed=args.seed,
                         use_ground_truth_start=not args.no_ground_truth_start,
                         initial_pose=start, rig=rig,
                         progress=progress if shown else None, dataset=dataset)
    if shown:
        print(file=sys.stderr)
    if len(result.t) == 0:
        print("error: the estimator never initialised (no rest of "
              f"{params.init.rest.duration_s} s and no in-motion alignment)", file=sys.stderr)
        return 1
    write_trajectory(args.out, result)
    report = offline_vio_report(args.dataset, dataset, result)
    how = "at rest" if result.init_method == "rest" else "in motion"
    bias = ", ".join(f"{v:.4f}" for v in result.init_gyro_bias)
    print(f"wrote {args.out}: {len(result.t)} poses, initialised {how} at "
          f"{result.t_initialised:.2f} s (gyro bias [{bias}] rad/s), "
          f"{result.keyframes} keyframes, {result.resets} resets")
    print(f"front end {report['frontend_ms']['median']:.1f} ms median "
          f"({report['frontend_ms']['p95']:.1f} p95) per frame", end="")
    print(f", back end {report['backend_ms']['median']:.1f} ms median "
          f"({report['backend_ms']['p95']:.1f} p95) per keyframe" if report["backend_ms"] else "")
    metrics = report.get("metrics")
    if metrics is not None:
        print(f"ATE RMSE {metrics['vio_ate_se3_rmse_m']:.4f} m SE(3)-aligned, "
              f"{metrics['vio_ate_posyaw_rmse_m']:.4f} m position+yaw-aligned, "
              f"{metrics['vio_ate_rmse_m']:.4f} m unaligned; final drift "
              f"{metrics['final_drift_m']:.3f} m = {100 * metrics['final_drift_fraction']:.2f} % "
              f"of {metrics['distance_m']:.1f} m; yaw drift {metrics['yaw_drift_deg']:.2f} deg")
        if "rpe_trans_rmse_m" in metrics:
            print(f"RPE over {metrics['rpe_delta_s']:.1f} s: {metrics['rpe_trans_rmse_m']:.4f} m, "
                  f"{metrics['rpe_rot_rmse_deg']:.3f} deg (RMSE)")
    else:
        print("no ground truth: no ATE / RPE")
    if args.json:
        write_report(args.json, report)
    return 0
