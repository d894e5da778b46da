"""The EuRoC export reads back with the layout, rates and timestamps it claims, its images are
what the cameras saw at their timestamps, and its IMU and ground truth agree with physics."""

import math

import cv2
import numpy as np
import pytest
import yaml
from pydrake.common import RandomGenerator
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.common.eigen_geometry import Quaternion
from pydrake.multibody.math import SpatialVelocity
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from vioquad_drake import cli
from vioquad_drake.estimation.vio.euroc_dataset import EurocDataset
from vioquad_drake.outputs.euroc_recorder import add_euroc_recorder
from vioquad_drake.outputs.sim_clock import SIM_EPOCH_NS
from vioquad_drake.vehicle.render_rig import RenderRig
from vioquad_drake.config.scenario import scenario_from_text

# In vacuum (no rotor or body drag), so that free fall reads zero specific force.
SCENARIO = ("sensors: {down_camera_enabled: false}\n"
            "vehicle: {aero: {rotor_drag_coefficient: 0.0, body_drag: [0.0, 0.0, 0.0]}}\n")
SECONDS = 0.45
SPIN = 0.8     # rad/s about body z


def read_csv(path):
    rows = [line.strip().split(",") for line in path.read_text().splitlines()
            if line.strip() and not line.startswith("#")]
    return rows


def read_yaml(path):
    return yaml.safe_load(path.read_text())


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """A tossed, spinning, disarmed vehicle falling through the world (in vacuum), recorded."""
    from vioquad_drake.vehicle.sim_vehicle import SimVehicle
    out = tmp_path_factory.mktemp("euroc")
    scenario = scenario_from_text(SCENARIO)
    builder = DiagramBuilder()
    vehicle = builder.AddNamedSystem("vehicle", SimVehicle(scenario.vehicle, scenario.world, scenario.pad,
                                                           sensors=scenario.sensors, faults=scenario.faults, seed=scenario.seed))
    for name, value in (("control", [9.81, 0, 0, 0]), ("vehicle_command", [0, 0, 0])):
        source = builder.AddSystem(ConstantVectorSource(value))
        builder.Connect(source.get_output_port(), vehicle.GetInputPort(name))
    recorder = add_euroc_recorder(builder, vehicle, scenario.sensors, out)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    diagram.SetRandomContext(context, RandomGenerator(3))
    plant = vehicle.plant
    plant_context = plant.GetMyMutableContextFromRoot(context)
    vehicle.set_body_state(vehicle.GetMyMutableContextFromRoot(context), [1.0, 2.0, 2.5], yaw=0.3)
    plant.SetFreeBodySpatialVelocity(plant_context, vehicle.body, SpatialVelocity(
        [0.0, 0.0, SPIN], [1.0, 0.5, 0.0]))
    simulator.AdvanceTo(SECONDS)
    recorder.finish()
    return out / "mav0", scenario


def test_layout_and_rates_are_as_claimed(dataset):
    root, _ = dataset
    imu_yaml = read_yaml(root / "imu0" / "sensor.yaml")
    imu = read_csv(root / "imu0" / "data.csv")
    stamps = np.array([int(r[0]) for r in imu])
    assert len(imu[0]) == 7
    assert np.all(np.diff(stamps) == round(1e9 / imu_yaml["rate_hz"]))
    assert stamps[0] == SIM_EPOCH_NS and len(stamps) >= SECONDS * imu_yaml["rate_hz"]
    np.testing.assert_array_equal(np.array(imu_yaml["T_BS"]["data"]).reshape(4, 4), np.eye(4))
    gt = read_csv(root / "state_groundtruth_estimate0" / "data.csv")
    assert len(gt[0]) == 17
    np.testing.assert_array_equal([int(r[0]) for r in gt], stamps)
    for cam in ("cam0", "cam1"):
        cal = read_yaml(root / cam / "sensor.yaml")
        rows = read_csv(root / cam / "data.csv")
        cam_stamps = np.array([int(r[0]) for r in rows])
        period = 1e9 / cal["rate_hz"]
        assert np.all(np.abs(np.diff(cam_stamps) - period) <= 1)
        assert len(rows) == math.floor(SECONDS * cal["rate_hz"]) + 1 or \
            len(rows) == math.floor(SECONDS * cal["rate_hz"])
        for stamp, name in rows:
            assert name == f"{stamp}.png" and len(stamp) == 19
            image = cv2.imread(str(root / cam / "data" / name), cv2.IMREAD_UNCHANGED)
            assert image.shape == (480, 752) and image.dtype == np.uint8
        # names sort as the stamps do (tools glob the folder and sort it)
        files = sorted(p.name for p in (root / cam / "data").iterdir())
        assert files == [name for _, name in rows]
        assert cam_stamps[0] == SIM_EPOCH_NS                  # the first frame at t = 0
        assert cal["resolution"] == [752, 480]
        assert cal["camera_model"] == "pinhole"
        assert cal["distortion_coefficients"] == [0.0, 0.0, 0.0, 0.0]


def test_calibration_is_the_camera_models(dataset):
    root, scenario = dataset
    rig_models = RenderRig(scenario.vehicle, scenario.world, scenario.pad, scenario.sensors).camera_models
    T = {}
    for cam, source in (("cam0", "stereo_left"), ("cam1", "stereo_right")):
        cal = read_yaml(root / cam / "sensor.yaml")
        k = rig_models[source].intrinsics
        np.testing.assert_allclose(cal["intrinsics"], [k.fx, k.fy, k.cx, k.cy], rtol=1e-8)
        T[cam] = np.array(cal["T_BS"]["data"]).reshape(4, 4)
        np.testing.assert_allclose(T[cam], rig_models[source].X_BC.GetAsMatrix4(), atol=1e-9)
    # cam1 is cam0 moved by the baseline along cam0's x (a rectified pair).
    T_01 = np.linalg.inv(T["cam0"]) @ T["cam1"]
    np.testing.assert_allclose(T_01[:3, 3], [0.11, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(T_01[:3, :3], np.eye(3), atol=1e-9)


def ground_truth(root):
    rows = read_csv(root / "state_groundtruth_estimate0" / "data.csv")
    # stamps as integers: a float of a 19-digit stamp is off by up to 128 ns
    return (np.array([int(r[0]) for r in rows], np.int64),
            np.array([[float(v) for v in r[1:]] for r in rows]))


def pose(row) -> RigidTransform:
    q = Quaternion(row[3:7] / np.linalg.norm(row[3:7]))
    return RigidTransform(RotationMatrix(q), row[0:3])


def test_each_image_is_what_the_camera_saw_at_its_timestamp(dataset):
    """Render the world at the ground-truth pose of a frame's timestamp: it matches the stored
    frame, and matches worse at the pose of the neighbouring frames' timestamps."""
    root, scenario = dataset
    stamps, gt = ground_truth(root)
    rig = RenderRig(scenario.vehicle, scenario.world, scenario.pad, scenario.sensors)
    rows = read_csv(root / "cam0" / "data.csv")
    checked = 0
    for stamp, name in rows[1:-1]:
        i = np.searchsorted(stamps, int(stamp))
        if i >= len(stamps) or stamps[i] != int(stamp):
            continue                  # frames at multiples of 0.1 s share an IMU instant
        stored = cv2.imread(str(root / "cam0" / "data" / name), cv2.IMREAD_GRAYSCALE).astype(float)
        errors = {}
        for shift in (-6, 0, 6):      # +-30 ms: about one frame earlier / later
            errors[shift] = np.abs(rig.grey("stereo_left", pose(gt[i + shift])) - stored).mean()
        assert errors[0] < 1.0
        assert errors[0] < 0.2 * min(errors[-6], errors[6])
        checked += 1
    assert checked >= 2


def test_imu_and_ground_truth_agree_with_the_physics(dataset):
    root, _ = dataset
    imu = np.array([[float(v) for v in r] for r in read_csv(root / "imu0" / "data.csv")])
    stamps, gt = ground_truth(root)
    t = (stamps - SIM_EPOCH_NS) * 1e-9
    late = t > 0.1              # after the rotors' thrust has decayed
    # Free fall: zero specific force, the spin about z (gyro first, then accel, in EuRoC order).
    np.testing.assert_allclose(imu[late, 1:4].mean(axis=0), [0.0, 0.0, SPIN], atol=3e-3)
    np.testing.assert_allclose(imu[late, 4:7].mean(axis=0), 0.0, atol=0.02)
    # Ground truth: velocity is the derivative of position, gravity pulls it down at -9.81.
    v_fd = np.gradient(gt[:, 0:3], t, axis=0)
    np.testing.assert_allclose(v_fd[late][1:-1], gt[late, 7:10][1:-1], atol=0.02)
    a_z = np.gradient(gt[:, 9], t)[late][1:-1]
    np.testing.assert_allclose(a_z.mean(), -9.81, atol=0.05)
    # q_RS turns at the spin about z; the biases are the (small) true ones.
    yaw = np.array([pose(row).rotation().ToRollPitchYaw().yaw_angle() for row in gt])
    rate = np.gradient(np.unwrap(yaw), t)[late][1:-1]
    np.testing.assert_allclose(rate, SPIN, atol=1e-3)
    assert np.abs(gt[:, 10:16]).max() < 0.05


def test_the_reader_puts_the_export_on_the_simulation_clock(dataset):
    """`vioquad vio`'s reader: seconds from the first IMU sample, which is simulation time 0;
    the ground truth back as the body's poses."""
    root, _ = dataset
    ds = EurocDataset(root.parent)
    assert ds.t0_ns == SIM_EPOCH_NS
    t_cam = ds.seconds(ds.cameras[0].stamps_ns)
    np.testing.assert_allclose(t_cam, np.arange(len(t_cam)) / ds.cameras[0].rate_hz, atol=1e-9)
    assert [t for t, _, _ in ds.stereo_pairs()] == list(t_cam)
    t_gt, p, _ = ds.body_poses()
    stamps, gt = ground_truth(root)
    np.testing.assert_allclose(t_gt, (stamps - SIM_EPOCH_NS) * 1e-9, atol=1e-12)
    np.testing.assert_allclose(p, gt[:, 0:3], atol=1e-12)


@pytest.mark.slow      # by CPU time: make test-fast leaves it out
def test_command_line_records_a_run(tmp_path):
    # 0.12 s: the stereo pair's 20 Hz frames at 0, 0.05 and 0.1 s, the IMU's 25 samples
    code = cli.main(["sim", "diagrams/sim_landing.yaml", "--duration", "0.12", "--quiet",
                     "--out", str(tmp_path / "out"), "--set", "sensors.down_camera_enabled=false",
                     "--set", "mission.kind=scripted",
                     "--record-euroc", str(tmp_path / "euroc")])
    assert code == 0
    root = tmp_path / "euroc" / "mav0"
    assert len(read_csv(root / "imu0" / "data.csv")) >= 20
    assert len(read_csv(root / "cam0" / "data.csv")) >= 3
    assert len(read_csv(root / "cam1" / "data.csv")) >= 3
    code = cli.main(["sim", "diagrams/sim_landing.yaml", "--duration", "0.1", "--quiet",
                     "--out", str(tmp_path / "out2"), "--set", "sensors.stereo.enabled=false",
                     "--set", "estimator.kind=ground_truth",
                     "--record-euroc", str(tmp_path / "euroc2")])
    assert code == 2
