"""A Kalibr camchain drives the VIO's rig (baseline, T_cam_imu of both cameras) and the image
time stamps (timeshift_cam_imu); where it disagrees with the scenario the error names both."""

import numpy as np
import pytest
import yaml

from vioquad_drake.config.loader import ScenarioError
from vioquad_drake.config.scenario import load_scenario
from vioquad_drake.core.camera_model import CameraModel
from vioquad_drake.core.paths import DIAGRAMS_DIR
from vioquad_drake.estimation.vio.gtsam_vio import stereo_rig_from_config
from vioquad_drake.hardware.camera_drivers import shifted
from vioquad_drake.hardware.kalibr import (calibrated_stereo, check_stereo_chain, load_camchain,
                                           stereo_rectifiers, target_matrix)

STEREO = load_scenario(DIAGRAMS_DIR / "hardware_landing.yaml").sensors.stereo


def translation(x=0.0, y=0.0, z=0.0):
    T = np.eye(4)
    T[:3, 3] = [x, y, z]
    return T


def chain_for(tmp_path, baseline, T_BL, right_error=np.eye(4), timeshift=0.0):
    """A camchain of an ideal pair: cam0 at T_BL in the body (= the IMU frame), cam1 `baseline`
    along cam0's +x; `right_error` moves cam1's T_cam_imu away from what T_cn_cnm1 says."""
    cam = STEREO.camera
    K = target_matrix(cam)
    T_c0_i = np.linalg.inv(T_BL)
    T_c1_c0 = translation(-baseline)                   # points: cam0 frame -> cam1 frame
    entry = {"camera_model": "pinhole", "distortion_model": "radtan",
             "distortion_coeffs": [0.0, 0.0, 0.0, 0.0], "resolution": [cam.width, cam.height],
             "intrinsics": [float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2])]}
    raw = {"cam0": {**entry, "T_cam_imu": T_c0_i.tolist(), "timeshift_cam_imu": timeshift},
           "cam1": {**entry, "T_cn_cnm1": T_c1_c0.tolist(),
                    "T_cam_imu": (right_error @ T_c1_c0 @ T_c0_i).tolist(),
                    "timeshift_cam_imu": timeshift}}
    path = tmp_path / "camchain.yaml"
    path.write_text(yaml.safe_dump(raw))
    return load_camchain(path)


def check(chain):
    size = (STEREO.camera.width, STEREO.camera.height)
    left, right, baseline = stereo_rectifiers(chain["cam0"], chain["cam1"],
                                              target_matrix(STEREO.camera), size)
    T_BL = check_stereo_chain(chain["cam0"], chain["cam1"], left.R, right.R, baseline, STEREO,
                              "camchain.yaml")
    return baseline, T_BL


def scenario_mount():
    return CameraModel.from_camera_config(STEREO.camera).X_BC.GetAsMatrix4()


def test_the_camchain_builds_the_vio_rig(tmp_path):
    # 0.4 mm longer baseline and the left camera 3 mm off the drawing: within tolerance, and
    # the rig takes the calibrated numbers, not the scenario's.
    T_BL = scenario_mount() @ translation(0.003)
    baseline, T_BL_chain = check(chain_for(tmp_path, STEREO.baseline + 0.0004, T_BL))
    rig = stereo_rig_from_config(calibrated_stereo(STEREO, baseline, T_BL_chain))
    assert rig.baseline == pytest.approx(STEREO.baseline + 0.0004, abs=1e-9)
    np.testing.assert_allclose(rig.T_IL, T_BL, atol=1e-9)


def test_a_baseline_that_is_not_the_scenarios_is_an_error_naming_both(tmp_path):
    with pytest.raises(ScenarioError, match=r"sensors.stereo.baseline.*0\.1050 m.*"
                                            rf"{STEREO.baseline:.4f} m"):
        check(chain_for(tmp_path, 0.105, scenario_mount()))


def test_a_mount_that_is_not_the_scenarios_is_an_error_naming_both(tmp_path):
    T_BL = scenario_mount() @ translation(0.0, 0.02)
    p = T_BL[:3, 3]
    with pytest.raises(ScenarioError, match=r"sensors.stereo.camera.X_PB.*left camera.*"
                                            rf"\[{p[0]:.4f}, {p[1]:.4f}, {p[2]:.4f}\].*20\.0 mm"):
        check(chain_for(tmp_path, STEREO.baseline, T_BL))


def test_the_right_cameras_own_T_cam_imu_is_checked(tmp_path):
    with pytest.raises(ScenarioError, match="right camera.*camchain.yaml cam1"):
        check(chain_for(tmp_path, STEREO.baseline, scenario_mount(),
                        right_error=translation(0.0, 0.0, 0.03)))


def test_timeshift_moves_capture_times_onto_the_imu_clock(tmp_path):
    chain = chain_for(tmp_path, STEREO.baseline, scenario_mount(), timeshift=-0.0042)
    assert chain["cam0"].timeshift_cam_imu == -0.0042
    clock = shifted(lambda: 10.0, chain["cam0"].timeshift_cam_imu)
    assert clock() == pytest.approx(10.0 - 0.0042)     # Kalibr: t_imu = t_cam + timeshift
