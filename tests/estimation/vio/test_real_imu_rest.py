"""Initialisation on a real IMU at rest with the rotors running: the first 6 s of EuRoC
V1_01 (tests/data/README.md). Its per-sample spread (0.1-1.3 m/s^2, 0.01-0.1 rad/s) and its
0.08 rad/s gyro bias are what a rest test of per-sample thresholds refused."""

from pathlib import Path

import numpy as np
import pytest

from vioquad_drake.core.rest_test import RestTest
from vioquad_drake.estimation.fallback.fallback_estimator import (FallbackMemory,
                                                                  fallback_step)
from vioquad_drake.estimation.vio.vio_estimator import VioEstimator, VioParams

from tests.vio_synthetic import scenario_stereo

DATA = Path(__file__).resolve().parents[2] / "data"


@pytest.fixture(scope="module")
def real():
    imu = np.loadtxt(DATA / "euroc_v1_01_imu_first_6s.csv.gz", delimiter=",", comments="#")
    gt = np.loadtxt(DATA / "euroc_v1_01_groundtruth_first_6s.csv.gz", delimiter=",",
                    comments="#")
    assert gt[0, 0] == imu[0, 0]                 # both start at the same stamp
    t = (imu[:, 0] - imu[0, 0]) * 1e-9
    return t, imu[:, 4:7], imu[:, 1:4], gt


def up_in_body(q):
    """World z in the body axes, from EuRoC's q_RS [w, x, y, z]."""
    w, x, y, z = q
    return np.array([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)])


def test_the_real_rest_is_too_noisy_for_per_sample_thresholds(real):
    """What the data is: at rest (ground truth moves < 2 cm/s) yet 0.1-1.3 m/s^2 of
    per-sample spread, and a mean rate of 0.08 rad/s that is all bias."""
    t, accel, gyro, gt = real
    window = (t >= 3.5) & (t < 4.0)
    t_gt = (gt[:, 0] - gt[0, 0]) * 1e-9
    assert np.max(np.linalg.norm(gt[t_gt < 4.8, 8:11], axis=1)) < 0.02
    assert np.max(accel[window].std(axis=0)) > 0.25
    assert np.linalg.norm(gyro[window].mean(axis=0)) > 0.075


def test_vio_initialises_on_the_real_rest_with_the_true_gyro_bias(real):
    """Fed the real IMU (run IMU-only: the images are not redistributed), the VIO initialises
    within the first second; its gyro bias is the ground truth's (ASL's estimate) within
    3 mrad/s and its tilt the ground truth's within 1 deg."""
    t, accel, gyro, gt = real
    _, _, rig = scenario_stereo()
    est = VioEstimator(rig, VioParams(vision=False))
    for ti, a, w in zip(t, accel, gyro):
        est.add_imu(ti, a, w)
        if int(round(ti * 200)) % 10 == 0:
            est.add_stereo(ti, None, None)
    assert est.initialised and est.init_method == "rest" and est.t_init < 1.0
    np.testing.assert_allclose(est.init_bias[1], gt[0, 11:14], atol=3e-3)
    R_WI = est.backend.nav.attitude().matrix()
    i = int(np.argmin(np.abs((gt[:, 0] - gt[0, 0]) * 1e-9 - est.t_init)))
    tilt = np.degrees(np.arccos(np.clip(np.dot(R_WI.T @ [0, 0, 1], up_in_body(gt[i, 4:8])),
                                        -1, 1)))
    assert tilt < 1.0


def test_fallback_initialises_on_the_real_rest(real):
    """The fallback estimator's block rest test on the same samples: initialised, its gyro
    bias the ground truth's within 3 mrad/s."""
    t, accel, gyro, gt = real
    mem = FallbackMemory()
    for ti, a, w in zip(t, accel, gyro):
        mem = fallback_step(mem, ti, np.concatenate([a, w]), None, None, 0.005, 0.0, 0.0)
        if mem.initialised:
            break
    assert mem.initialised and mem.t_initialised < 1.5
    np.testing.assert_allclose(mem.gyro_bias, gt[0, 11:14], atol=3e-3)


def test_rest_thresholds_separate_the_real_rest_from_the_real_flight(real):
    """The 0.5 s windows of the rest (1.5-4.5 s) pass the IMU part of the test; those of the
    take-off (5.0-5.5 s on) do not."""
    from vioquad_drake.core.rest_test import block_stats, still
    t, accel, gyro, _ = real
    rest = RestTest()
    for t0 in np.arange(1.5, 4.01, 0.25):
        w = (t >= t0) & (t < t0 + 0.5)
        assert still(block_stats(accel[w], gyro[w], 200.0, rest), rest, image_motion_px=0.0)
    for t0 in (5.0, 5.25, 5.5):
        w = (t >= t0) & (t < t0 + 0.5)
        assert not still(block_stats(accel[w], gyro[w], 200.0, rest), rest, image_motion_px=0.0)
