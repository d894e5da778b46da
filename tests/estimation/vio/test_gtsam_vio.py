"""GtsamVio as a system: the LeafSystem, `vioquad vio` on the rendered flight, and the EuRoC
reader (the initialisation is in test_vio_estimator.py, the offline replay in
test_vio_offline.py). The accuracy tests run on the session's one rendered flight (conftest `vio_flight`:
30 s of diagrams/vio_flight.yaml flown on the VIO itself, recorded as EuRoC) against the
simulator's ground truth; the reader is also tested on a synthetic dataset with radtan
distortion, the IMU on its own axes and IMU data before and after the images."""

import json

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from tests.vio_flight_fixture import replay_args
from tests.vio_synthetic import (Flight, TexturedRoom, lawnmower_flight, rotor_vibration,
                                 write_euroc)
from vioquad_drake.cli import main
from vioquad_drake.estimation.vio.euroc_dataset import EurocDataset, EurocError
from vioquad_drake.core.port_types import GRAVITY, VioStatus
from vioquad_drake.config.scenario import scenario_from_text
from vioquad_drake.estimation.vio.gtsam_vio import GtsamVio
from vioquad_drake.estimation.vio.trajectory_metrics import interpolate_poses, read_tum

slow = pytest.mark.slow


def run_cli(tmp_path, capsys, euroc, name, *extra):
    out = tmp_path / f"{name}.txt"
    report = tmp_path / f"{name}.json"
    code = main(["vio", str(euroc), "--out", str(out), "--json", str(report), "--quiet", *extra])
    printed = capsys.readouterr().out
    assert code == 0, printed
    return read_tum(out), json.loads(report.read_text()), printed


# ---- the LeafSystem without rendering ------------------------------------------------------

def test_leaf_system_ports_and_output_before_initialisation():
    scenario = scenario_from_text("vehicle: {initial_position: [1.0, -2.0], initial_yaw: 0.5}")
    vio = GtsamVio.from_configs(scenario.estimator.vio, scenario.sensors.stereo,
                                scenario.sensors.imu, [1.0, -2.0, 0.1], 0.5)
    for name in ("imu", "imu_time", "stereo_left_image", "stereo_right_image",
                 "stereo_left_image_time", "stereo_right_image_time"):
        vio.GetInputPort(name)
    simulator = Simulator(vio)
    context = simulator.get_mutable_context()
    vio.GetInputPort("imu").FixValue(context, [0.0, 0.0, GRAVITY, 0.0, 0.0, 0.0])
    vio.GetInputPort("stereo_left_image_time").FixValue(context, [-1.0])
    vio.GetInputPort("stereo_right_image_time").FixValue(context, [-1.0])
    simulator.Initialize()
    simulator.AdvanceTo(0.3)
    x = vio.GetOutputPort("state_estimate").Eval(context)
    status = vio.GetOutputPort("vio_status").Eval(context)
    assert isinstance(status, VioStatus) and not status.initialised and not status.healthy
    np.testing.assert_allclose(x[0:3], [1.0, -2.0, 0.1])
    np.testing.assert_allclose(x[3:6], 0.0)
    np.testing.assert_allclose(x[6:10], [np.cos(0.25), 0, 0, np.sin(0.25)], atol=1e-12)
    # with the IMU sampled at every tick (no imu_time) and no camera, it stays uninitialised
    assert vio.estimator(context).frames == 0


# ---- the rendered flight ---------------------------------------------------------------------

@slow
def test_accuracy_on_the_rendered_search_flight(offline):
    (t, p, q), report = offline
    m = report["metrics"]
    assert m["distance_m"] > 12.0 and m["duration_s"] > 28.0
    assert m["vio_ate_se3_rmse_m"] < 0.05
    assert m["vio_ate_rmse_m"] < 0.05                 # in W as initialised, no alignment
    # aligning on 4 degrees of freedom fits no better than on 6, and no worse than none
    assert m["vio_ate_se3_rmse_m"] <= m["vio_ate_posyaw_rmse_m"] <= m["vio_ate_rmse_m"]
    assert m["final_drift_fraction"] < 0.01
    assert abs(m["yaw_drift_deg"]) < 1.0
    assert report["resets"] == 0 and report["healthy_fraction"] > 0.95


@slow
def test_online_estimate_flew_the_mission(vio_flight):
    """The closed loop on VIO: the online estimate at 100 Hz (IMU-propagated between frames)
    against the truth, without alignment, over the whole flight."""
    s = vio_flight.summary
    assert s["vio_ate_rmse_m"] is not None and s["vio_ate_rmse_m"] < 0.05
    modes = [m for _, m in s["modes"]]
    assert modes[:4] == ["idle", "takeoff", "hover", "waypoints"]


@slow
def test_vision_is_used_imu_only_is_10x_worse(vio_flight, offline, tmp_path, capsys):
    _, report = offline
    _, imu_report, _ = run_cli(tmp_path, capsys, vio_flight.euroc, "imu", "--imu-only",
                               *replay_args(vio_flight))
    assert (imu_report["metrics"]["vio_ate_se3_rmse_m"]
            > 10 * report["metrics"]["vio_ate_se3_rmse_m"])


@slow
def test_ten_percent_of_frames_dropped(vio_flight, offline, tmp_path, capsys):
    _, report = offline
    (t, _, _), dropped, printed = run_cli(tmp_path, capsys, vio_flight.euroc, "dropped",
                                          "--drop-fraction", "0.1", "--seed", "3",
                                          *replay_args(vio_flight))
    assert len(t) < 0.93 * report["poses"]
    assert dropped["metrics"]["vio_ate_se3_rmse_m"] < 2 * report["metrics"]["vio_ate_se3_rmse_m"]
    assert "ATE RMSE" in printed and "RPE" in printed


def _half_size_pair(distortion=None):
    """A forward stereo pair at half EuRoC size, 11 cm baseline (radtan `distortion` or none)."""
    K = np.array([[224.0, 0, 187.5], [0, 224.0, 119.5], [0, 0, 1]])
    R_BC = np.array([[0, 0, 1.0], [-1, 0, 0], [0, -1, 0]])
    cams = []
    for y in (0.055, -0.055):
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R_BC, [0.1, y, 0.0]
        cams.append(dict(K=K, D=None if distortion is None else np.array(distortion), T_BC=T,
                         width=376, height=240))
    return cams


# ---- the EuRoC reader on a synthetic, distorted dataset ----------------------------------------

def test_euroc_reader_distortion_imu_axes_and_margins(tmp_path, capsys):
    """A half-size radtan-distorted pair, the IMU mounted rotated (T_BS of imu0 not identity)
    and recording 0.4 s before and after the cameras: the reader rectifies, rotates the IMU
    into the body, and the run tracks the ground truth (given in the body frame)."""
    cams = _half_size_pair(distortion=[-0.28, 0.074, 2e-4, 1.8e-5])
    T_BI = np.eye(4)
    T_BI[:3, :3] = np.array([[0, -1.0, 0], [1, 0, 0], [0, 0, 1]])     # IMU yawed 90 deg
    flight = lawnmower_flight(7.0, rest=1.4, seed=2)
    write_euroc(tmp_path / "ds", flight, cams, fps=20.0, world=TexturedRoom(seed=5), T_BI=T_BI,
                imu_margin_s=(0.4, 0.4))
    ds = EurocDataset(tmp_path / "ds")
    assert ds.stereo_rig().maps is not None
    np.testing.assert_allclose(ds.imu.T_BS, T_BI)
    np.testing.assert_allclose(ds.ground_truth.velocity, flight.truth[:, 3:6], atol=1e-6)
    t_imu, t_cam = ds.seconds(ds.imu.stamps_ns), ds.seconds(ds.cameras[0].stamps_ns)
    assert t_imu[0] < t_cam[0] - 0.3 and t_imu[-1] > t_cam[-1] + 0.3
    assert ds.seconds(ds.cameras[0].stamps_ns[0]) == pytest.approx(0.4, abs=2e-3)
    (t, p, q), report, printed = run_cli(tmp_path, capsys, tmp_path / "ds", "syn")
    assert "ATE RMSE" in printed
    assert report["metrics"]["vio_ate_rmse_m"] < 0.05
    assert abs(report["metrics"]["yaw_drift_deg"]) < 1.0
    t_gt, p_gt, q_gt = ds.body_poses()
    p_true, _, inside = interpolate_poses(t - ds.t0_ns * 1e-9, t_gt, p_gt, q_gt)
    assert inside.all() and np.max(np.linalg.norm(p - p_true, axis=1)) < 0.08


@pytest.mark.slow
def test_vio_on_a_v1_01_like_sequence_with_rotors_running(tmp_path, capsys):
    """As EuRoC V1_01 begins: 2 s on the ground with the rotors running (per-sample spread
    0.4-0.6 m/s^2, 0.02 rad/s) and a 0.08 rad/s gyro bias, then the take-off and a lawnmower
    flight, rendered: `vioquad vio` with its defaults initialises at rest at once, takes the
    mean rate for the bias (the images did not move), and tracks to ATE < 3 cm."""
    flight = lawnmower_flight(12.0, rest=2.0, seed=3)
    accel, gyro = rotor_vibration(flight.t_imu, seed=1)
    bias = np.array([-0.002, 0.02, 0.08])
    imu = flight.imu + np.hstack([accel, gyro + bias])
    flight = Flight(t_imu=flight.t_imu, imu=imu, truth_t=flight.truth_t, truth=flight.truth,
                    bias=flight.bias)
    assert np.max(imu[:300, :3].std(axis=0)) > 0.3                   # rotors running
    write_euroc(tmp_path / "ds", flight, _half_size_pair(), fps=20.0, world=TexturedRoom(seed=5))
    _, report, printed = run_cli(tmp_path, capsys, tmp_path / "ds", "v101")
    assert report["init_method"] == "rest" and report["initialised_at_s"] < 1.0
    np.testing.assert_allclose(report["init_gyro_bias"], bias + flight.bias[0, 3:], atol=3e-3)
    assert report["metrics"]["vio_ate_se3_rmse_m"] < 0.03
    assert report["metrics"]["vio_ate_rmse_m"] < 0.05


def test_vio_on_images_that_start_mid_flight_initialises_in_motion(tmp_path, capsys):
    """The real front end on rendered frames of a sequence that never rests (it starts 3 s
    into a flight, at 0.47 m/s), with a 0.05-0.06 rad/s gyro bias: `vioquad vio` initialises in
    motion within 2 s, finds the bias, and tracks the ground truth."""
    full = lawnmower_flight(10.0, rest=1.0, seed=2)
    i = int(3.0 * 200)
    bias = np.array([0.05, -0.04, 0.06])
    flight = Flight(t_imu=full.t_imu[i:] - full.t_imu[i], imu=full.imu[i:] + np.r_[0, 0, 0, bias],
                    truth_t=full.truth_t[i:] - full.truth_t[i], truth=full.truth[i:],
                    bias=full.bias[i:])
    assert np.linalg.norm(flight.truth[0, 3:6]) > 0.3
    write_euroc(tmp_path / "ds", flight, _half_size_pair(), fps=20.0, world=TexturedRoom(seed=5))
    (t, p, q), report, printed = run_cli(tmp_path, capsys, tmp_path / "ds", "moving")
    assert report["init_method"] == "motion" and "in motion" in printed
    assert report["initialised_at_s"] < 2.0
    np.testing.assert_allclose(report["init_gyro_bias"], bias + flight.bias[0, 3:], atol=0.01)
    assert report["metrics"]["vio_ate_rmse_m"] < 0.05
    ds = EurocDataset(tmp_path / "ds")
    t_gt, p_gt, q_gt = ds.body_poses()
    p_true, _, inside = interpolate_poses(t - ds.t0_ns * 1e-9, t_gt, p_gt, q_gt)
    assert inside.all() and np.max(np.linalg.norm(p - p_true, axis=1)) < 0.08


def test_euroc_reader_names_what_is_wrong(tmp_path):
    with pytest.raises(EurocError, match="cam0"):
        EurocDataset(tmp_path)
    for sub in ("cam0", "cam1", "imu0"):
        (tmp_path / "mav0" / sub).mkdir(parents=True)
    (tmp_path / "mav0" / "cam0" / "sensor.yaml").write_text("%YAML:1.0\ncamera_model: pinhole\n")
    with pytest.raises(EurocError, match="intrinsics"):
        EurocDataset(tmp_path)
