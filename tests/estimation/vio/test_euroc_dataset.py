"""The EuRoC reader on the real dataset's own files: the sensor.yaml and data.csv texts of
MH_01_easy (its calibration, CRLF line ends, OpenCV's %YAML:1.0 header, 19-digit stamps, the
ground truth starting after the IMU), cut to a few rows."""

import numpy as np
import pytest

from vioquad_drake.estimation.vio.euroc_dataset import EurocDataset, EurocError

CAM0_YAML = """%YAML:1.0
---
# General sensor definitions.
sensor_type: camera
comment: VI-Sensor cam0 (MT9M034)

# Sensor extrinsics wrt. the body-frame.
T_BS:
  cols: 4
  rows: 4
  data: [0.0148655429818, -0.999880929698, 0.00414029679422, -0.0216401454975,
         0.999557249008, 0.0149672133247, 0.025715529948, -0.064676986768,
        -0.0257744366974, 0.00375618835797, 0.999660727178, 0.00981073058949,
         0.0, 0.0, 0.0, 1.0]

# Camera specific definitions.
rate_hz: 20
resolution: [752, 480]
camera_model: pinhole
intrinsics: [458.654, 457.296, 367.215, 248.375] #fu, fv, cu, cv
distortion_model: radial-tangential
distortion_coefficients: [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]
"""
CAM1_YAML = CAM0_YAML.replace("cam0", "cam1").replace(
    """  data: [0.0148655429818, -0.999880929698, 0.00414029679422, -0.0216401454975,
         0.999557249008, 0.0149672133247, 0.025715529948, -0.064676986768,
        -0.0257744366974, 0.00375618835797, 0.999660727178, 0.00981073058949,""",
    """  data: [0.0125552670891, -0.999755099723, 0.0182237714554, -0.0198435579556,
         0.999598781151, 0.0130119051815, 0.0251588363115, 0.0453689425024,
        -0.0253898008918, 0.0179005838253, 0.999517347078, 0.00786212447038,""").replace(
    "[458.654, 457.296, 367.215, 248.375]", "[457.587, 456.134, 379.999, 255.238]").replace(
    "[-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]",
    "[-0.28368365,  0.07451284, -0.00010473, -3.55590700e-05]")
IMU_YAML = """%YAML:1.0
---
#Default imu sensor yaml file
sensor_type: imu
comment: VI-Sensor IMU (ADIS16448)

# Sensor extrinsics wrt. the body-frame.
T_BS:
  cols: 4
  rows: 4
  data: [1.0, 0.0, 0.0, 0.0,
         0.0, 1.0, 0.0, 0.0,
         0.0, 0.0, 1.0, 0.0,
         0.0, 0.0, 0.0, 1.0]
rate_hz: 200

# inertial sensor noise model parameters (static)
gyroscope_noise_density: 1.6968e-04     # [ rad / s / sqrt(Hz) ]   ( gyro "white noise" )
gyroscope_random_walk: 1.9393e-05       # [ rad / s^2 / sqrt(Hz) ] ( gyro bias diffusion )
accelerometer_noise_density: 2.0000e-3  # [ m / s^2 / sqrt(Hz) ]   ( accel "white noise" )
accelerometer_random_walk: 3.0000e-3    # [ m / s^3 / sqrt(Hz) ].  ( accel bias diffusion )
"""
IMU_CSV = """#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]
1403636579758555392,-0.099134701513277898,0.14032447186034408,0.02443460952792061,8.1476917083333333,-0.37592158333333331,-2.4026292558333333
1403636579763555584,-0.099134701513277898,0.13823007675795093,0.021642082724729685,8.033280791666666,-0.40861041666666664,-2.4026292558333333
1403636579768555520,-0.098436569812480182,0.12775810124598494,0.014660765716752368,7.8861810416666662,-0.42495483333333334,-2.4271459058333334
1403636579773555456,-0.10262536001726656,0.11868238913561441,0.0076794487087750520,7.8289755833333325,-0.37592158333333331,-2.4434903224999998
"""   # noqa: E501
CAM_CSV = """#timestamp [ns],filename
1403636579763555584,1403636579763555584.png
1403636579813555456,1403636579813555456.png
"""
GT_CSV = """#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], q_RS_z [], v_RS_R_x [m s^-1], v_RS_R_y [m s^-1], v_RS_R_z [m s^-1], b_w_RS_S_x [rad s^-1], b_w_RS_S_y [rad s^-1], b_w_RS_S_z [rad s^-1], b_a_RS_S_x [m s^-2], b_a_RS_S_y [m s^-2], b_a_RS_S_z [m s^-2]
1403636580838555648,4.688319,-1.786938,0.783338,0.534108,-0.153029,-0.827383,-0.082152,-0.027876,0.033207,0.800006,-0.003172,0.021267,0.078502,-0.025266,0.136696,0.075593
1403636580843555328,4.688177,-1.786770,0.787350,0.534640,-0.152990,-0.826976,-0.082863,-0.029272,0.033992,0.804771,-0.003172,0.021267,0.078502,-0.025266,0.136696,0.075593
"""   # noqa: E501


@pytest.fixture
def mh01(tmp_path):
    root = tmp_path / "MH_01_easy" / "mav0"
    files = {"cam0/sensor.yaml": CAM0_YAML, "cam1/sensor.yaml": CAM1_YAML,
             "cam0/data.csv": CAM_CSV, "cam1/data.csv": CAM_CSV,
             "imu0/sensor.yaml": IMU_YAML, "imu0/data.csv": IMU_CSV,
             "state_groundtruth_estimate0/data.csv": GT_CSV}
    for name, text in files.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        # the real files end their lines in CRLF
        (root / name).write_bytes(text.replace("\n", "\r\n").encode())
    return root.parent


def test_reads_the_real_euroc_layout(mh01):
    ds = EurocDataset(mh01)
    assert ds.t0_ns == 1403636579758555392
    np.testing.assert_allclose(ds.seconds(ds.imu.stamps_ns), [0.0, 0.005000192, 0.010000128,
                                                              0.015000064], atol=1e-12)
    pairs = ds.stereo_pairs()
    assert [round(t, 9) for t, _, _ in pairs] == [0.005000192, 0.055000064]
    assert pairs[0][1].endswith("cam0/data/1403636579763555584.png")
    cam0, cam1 = ds.cameras
    np.testing.assert_allclose(cam0.K, [[458.654, 0, 367.215], [0, 457.296, 248.375], [0, 0, 1]])
    np.testing.assert_allclose(cam1.D, [-0.28368365, 0.07451284, -0.00010473, -3.55590700e-05])
    assert cam0.T_BS[1, 3] == pytest.approx(-0.064676986768)
    assert ds.imu.noise["gyroscope_noise_density"] == pytest.approx(1.6968e-04)
    np.testing.assert_allclose(ds.imu.accel[0], [8.1476917083333333, -0.37592158333333331,
                                                 -2.4026292558333333])
    # the ground truth starts 1.08 s after the IMU, in the body frame (identity T_BS)
    t, p, q = ds.body_poses()
    np.testing.assert_allclose(t, [1.080000256, 1.084999936], atol=1e-12)
    np.testing.assert_allclose(p[0], [4.688319, -1.786938, 0.783338])
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    assert abs(abs(q[0] @ [0.534108, -0.153029, -0.827383, -0.082152]) - 1) < 1e-5
    # the rectified pair: the baseline of the real rig, ~11 cm
    rig = ds.stereo_rig()
    assert rig.baseline == pytest.approx(0.110, abs=0.002)


def test_imu_sampling_is_point_for_euroc_and_read_from_our_sensor_yaml(mh01):
    """EuRoC's own imu0/sensor.yaml has no `sampling`: point samples. Ours says `mean` (the
    recorder writes the scenario's) and the offline VIO integrates them as means; a value
    that is neither is refused, naming the file."""
    from vioquad_drake.estimation.vio.offline_runner import params_for
    from vioquad_drake.estimation.vio.vio_estimator import VioParams
    assert EurocDataset(mh01).imu.sampling == "point"
    assert not params_for(EurocDataset(mh01), VioParams()).imu_interval_means
    yaml_path = mh01 / "mav0" / "imu0" / "sensor.yaml"
    text = yaml_path.read_bytes().decode()
    yaml_path.write_text(text + "sampling: mean\n")
    assert params_for(EurocDataset(mh01), VioParams()).imu_interval_means
    yaml_path.write_text(text + "sampling: average\n")
    with pytest.raises(EurocError, match=r"imu0/sensor.yaml: sampling must be mean or point"):
        EurocDataset(mh01).imu
