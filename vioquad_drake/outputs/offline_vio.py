"""What `vioquad vio` makes of GtsamVio's estimator run offline over a EuRoC ASL folder
(estimation.vio.offline_runner): the estimator's settings from a scenario, the trajectory in the
TUM format (`timestamp tx ty tz qx qy qz qw`, the body in W, timestamps in seconds of the
dataset's clock) and the run's report (poses, initialisation, keyframes, resets, health, the
front end's and back end's wall times, and where the dataset has ground truth the ATEs under
the names of a run's summary.json, `vio_ate_rmse_m` (unaligned), `vio_ate_se3_rmse_m` and
`vio_ate_posyaw_rmse_m` (estimation.vio.trajectory_metrics), and the RPE)."""

import json
from pathlib import Path

import numpy as np

from vioquad_drake.core.timing_stats import timing_stats
from vioquad_drake.estimation.vio.offline_runner import evaluate_against_ground_truth
from vioquad_drake.estimation.vio.trajectory_metrics import write_tum
from vioquad_drake.estimation.vio.vio_estimator import VioParams


def offline_vio_settings(scenario, scenario_sensors: bool = False, imu_only: bool = False):
    """(VioParams, stereo rig or None) for the run: the scenario's `estimator.vio`, vision off
    with `imu_only`. With `scenario_sensors` the scenario's own stereo pair and IMU noise (a
    replay of a flight it recorded), else None: the dataset's calibration and IMU noise."""
    rig = None
    if scenario_sensors:
        from vioquad_drake.estimation.vio.gtsam_vio import stereo_rig_from_config
        rig = stereo_rig_from_config(scenario.sensors.stereo)
    params = VioParams.from_configs(scenario.estimator.vio,
                                    scenario.sensors.imu if scenario_sensors else None,
                                    vision=not imu_only)
    return params, rig


def write_trajectory(path, result) -> None:
    """The run's poses as a TUM trajectory file."""
    write_tum(path, result.stamps_ns, result.states[:, 0:3], result.states[:, 6:10])


def offline_vio_report(dataset_path, dataset, result) -> dict:
    """The report of an OfflineResult on `dataset` (read from `dataset_path`); "metrics" only
    where the dataset has ground truth."""
    report = {"dataset": str(dataset_path), "poses": int(len(result.t)),
              "initialised_at_s": result.t_initialised, "init_method": result.init_method,
              "init_gyro_bias": None if result.init_gyro_bias is None
              else [float(v) for v in result.init_gyro_bias],
              "keyframes": result.keyframes,
              "resets": result.resets, "healthy_fraction": float(np.mean(result.healthy)),
              "frontend_ms": timing_stats(result.frontend_ms * 1e-3),
              "backend_ms": timing_stats(result.backend_ms * 1e-3)
              if len(result.backend_ms) else None}
    metrics = evaluate_against_ground_truth(dataset, result)
    if metrics is not None:
        report["metrics"] = metrics
    return report


def write_report(path, report: dict) -> None:
    Path(path).write_text(json.dumps(report, indent=2) + "\n")
