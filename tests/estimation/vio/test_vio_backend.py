"""GtsamVio's back end (GTSAM) and initialisation, on exact synthetic geometry: a flat-output
flight (rest, take-off, lawnmower legs) with its IMU from differential flatness plus
EuRoC-like noise and bias walk, and the true projections of known landmarks as features."""

import gtsam
import numpy as np
import pytest

from vioquad_drake.core.port_types import GRAVITY
from vioquad_drake.core.rotations import quat_to_rotation, quat_to_yaw
from vioquad_drake.estimation.vio.stereo_front_end import StereoFrame
from vioquad_drake.estimation.vio.vio_backend import BackendParams, VioBackend, imu_params
from vioquad_drake.estimation.vio.vio_estimator import (VioEstimator, VioParams,
                                                        gravity_aligned_rotation)

from tests.vio_synthetic import (ProjectingFrontEnd, lawnmower_flight, room_landmarks,
                                 run_estimator, scenario_stereo, truth_at)

DURATION = 12.0


def make_estimator(flight, vision=True, params=None):
    model, baseline, rig = scenario_stereo()
    est = VioEstimator(rig, params or VioParams(vision=vision),
                       initial_position=flight.truth[0, :3],
                       initial_yaw=quat_to_yaw(flight.truth[0, 6:10]))
    est.frontend = ProjectingFrontEnd(flight, model, baseline, room_landmarks())
    return est


@pytest.fixture(scope="module")
def flight():
    return lawnmower_flight(DURATION, rest=1.0, seed=4, yaw=0.3)


@pytest.fixture(scope="module")
def vision_run(flight):
    est = make_estimator(flight)
    return est, run_estimator(est, flight, DURATION)


def position_errors(flight, times, states):
    p, _, _ = truth_at(flight, times)
    return np.linalg.norm(states[:, 0:3] - p, axis=1)


def test_imu_covariances_are_continuous_time():
    p = BackendParams(gyro_noise_density=2e-4, accel_noise_density=3e-3, gyro_random_walk=4e-5,
                      accel_random_walk=5e-3)
    params = imu_params(p)
    np.testing.assert_allclose(np.diag(params.getGyroscopeCovariance()), 4e-8)
    np.testing.assert_allclose(np.diag(params.getAccelerometerCovariance()), 9e-6)
    np.testing.assert_allclose(np.diag(params.getBiasOmegaCovariance()), 1.6e-9)
    np.testing.assert_allclose(np.diag(params.getBiasAccCovariance()), 2.5e-5)
    np.testing.assert_allclose(params.n_gravity, [0.0, 0.0, -GRAVITY])


def test_gravity_alignment_matches_a_tilted_body():
    R_true = (gtsam.Rot3.Ypr(0.7, 0.08, -0.05)).matrix()     # yaw, pitch, roll
    f_B = R_true.T @ np.array([0.0, 0.0, GRAVITY])
    R = gravity_aligned_rotation(f_B, 0.7)
    np.testing.assert_allclose(R, R_true, atol=1e-12)


def test_initialisation_at_rest_from_imu_alone():
    """A tilted vehicle at rest with gyro and accelerometer biases: attitude from gravity,
    yaw and position as given, gyro bias from the mean rate; nothing before the rest window."""
    rng = np.random.default_rng(1)
    model, baseline, rig = scenario_stereo()
    R_WB = gtsam.Rot3.Ypr(-0.4, -0.05, 0.07).matrix()
    b_g = np.array([0.01, -0.02, 0.015])
    b_a = np.array([0.0, 0.0, 0.04])
    est = VioEstimator(rig, VioParams(vision=False), initial_position=[1.0, 2.0, 0.1],
                       initial_yaw=-0.4)
    dt = 0.005
    for k in range(200):                            # 1 s at rest, EuRoC-like noise
        t = k * dt
        f = R_WB.T @ [0, 0, GRAVITY] + b_a + rng.normal(0, 2e-3 / np.sqrt(dt), 3)
        w = b_g + rng.normal(0, 1.7e-4 / np.sqrt(dt), 3)
        est.add_imu(t, f, w)
        if k == 60:                                 # 0.3 s: not yet the 0.5 s window
            est.add_stereo(t, None, None)
            assert not est.initialised
            x = est.state_estimate()
            np.testing.assert_allclose(x[0:3], [1.0, 2.0, 0.1])
    est.add_stereo(t, None, None)                   # a frame at the newest sample's time
    assert est.initialised and est.status().initialised
    x = est.state_estimate()
    R = quat_to_rotation(x[6:10])
    angle = np.arccos(np.clip((np.trace(R.T @ R_WB) - 1) / 2, -1, 1))
    assert angle < np.radians(0.1)
    np.testing.assert_allclose(x[0:3], [1.0, 2.0, 0.1], atol=1e-9)
    np.testing.assert_allclose(x[3:6], 0.0, atol=1e-9)
    # the mean of 0.5 s of white noise: sigma = 1.7e-4 / sqrt(0.5) = 2.4e-4 rad/s per axis
    np.testing.assert_allclose(est.backend.bias.gyroscope(), b_g, atol=1e-3)


def test_no_initialisation_while_moving(flight):
    """In flight (accelerating, turning) the rest test refuses: the output stays the given
    start pose, finite, and the status says not initialised."""
    est = make_estimator(flight, vision=False)
    moving = (flight.t_imu > 4.0) & (flight.t_imu < 6.0)
    for t, m in zip(flight.t_imu[moving], flight.imu[moving]):
        est.add_imu(t, m[:3], m[3:])
        est.add_stereo(t + 1e-4, None, None)
    assert not est.initialised and not est.status().initialised
    x = est.state_estimate()
    assert np.all(np.isfinite(x))
    np.testing.assert_allclose(x[0:3], flight.truth[0, :3])


def test_stereo_inertial_smoother_tracks_the_flight(vision_run, flight):
    est, (times, states, statuses) = vision_run
    err = position_errors(flight, times, states)
    assert statuses[-1].initialised and statuses[-1].healthy
    assert est.backend.resets == 0
    assert np.sqrt(np.mean(err ** 2)) < 0.03
    yaw_err = [quat_to_yaw(x[6:10]) - quat_to_yaw(y[6:10])
               for x, y in zip(states, truth_at(flight, times)[2])]
    assert np.max(np.abs(np.degrees(np.angle(np.exp(1j * np.array(yaw_err)))))) < 0.5
    # the gyro bias is observable in flight: the estimate ends near the truth
    np.testing.assert_allclose(est.backend.bias.gyroscope(), flight.bias[-1, 3:], atol=1e-3)
    _, _, x_true = truth_at(flight, times)
    assert np.sqrt(np.mean(np.sum((states[:, 3:6] - x_true[:, 3:6]) ** 2, 1))) < 0.05


def test_vision_beats_imu_only_propagation_by_10x(vision_run, flight):
    _, (times, states, _) = vision_run
    est = make_estimator(flight, vision=False)
    t_imu, s_imu, _ = run_estimator(est, flight, DURATION)
    err_vision = np.sqrt(np.mean(position_errors(flight, times, states) ** 2))
    err_imu = np.sqrt(np.mean(position_errors(flight, t_imu, s_imu) ** 2))
    assert err_imu > 10 * err_vision


def test_interval_mean_samples_are_integrated_as_means():
    """The flight's IMU noise-free at 2 kHz, then at 200 Hz either sampled (point) or averaged
    over each period (mean, `sensors.imu.sampling: mean`). IMU-only propagation of the means
    integrated as means (`imu_interval_means`) drifts as little as the point samples'
    midpoint rule; the midpoint rule between means lags half a sample and drifts more."""
    import dataclasses as dc
    duration, n = 6.0, 10
    fine = lawnmower_flight(duration, rest=1.0, seed=4, yaw=0.3, rate=2000.0, noise=False)
    k = np.arange(0, len(fine.t_imu), n)
    means = [fine.imu[0]] + [(0.5 * fine.imu[a] + fine.imu[a + 1:b].sum(axis=0)
                              + 0.5 * fine.imu[b]) / n for a, b in zip(k[:-1], k[1:])]
    point = dc.replace(fine, t_imu=fine.t_imu[k], imu=fine.imu[k], truth_t=fine.t_imu[k],
                       truth=fine.truth[k], bias=np.zeros((len(k), 6)))
    mean = dc.replace(point, imu=np.array(means))

    def drift(flight, as_means):
        est = make_estimator(flight, params=VioParams(vision=False, imu_interval_means=as_means))
        times, states, _ = run_estimator(est, flight, duration)
        return np.sqrt(np.mean(position_errors(flight, times, states) ** 2))

    reference = drift(point, False)
    assert drift(mean, True) < 1.1 * reference
    assert drift(mean, False) > 1.4 * reference


def _started_backend():
    _, _, rig = scenario_stereo()
    backend = VioBackend(BackendParams(), rig.fx, rig.fy, rig.cx, rig.cy, rig.baseline, rig.T_IL)
    backend.start(0.0, gtsam.NavState(gtsam.Pose3(gtsam.Rot3(), [0, 0, 1.5]), np.zeros(3)),
                  gtsam.imuBias.ConstantBias())
    return backend


def _hover_pim(backend, seconds):
    pim = backend.new_pim()
    for _ in range(int(round(seconds / 0.005))):
        pim.integrateMeasurement(np.array([0.0, 0.0, GRAVITY]), np.zeros(3), 0.005)
    return pim


NO_FEATURES = StereoFrame(t=0.0, keyframe=True, ids=np.zeros(0, np.int64), uv=np.zeros((0, 2)),
                          u_right=np.zeros(0))


def test_indeterminant_system_resets_and_flags_unhealthy():
    """A keyframe at the same time as the last one (a zero-length IMU factor) is an
    indeterminant system for GTSAM: the smoother restarts at the last state, unhealthy."""
    backend = _started_backend()
    assert backend.add_keyframe(0.3, _hover_pim(backend, 0.3), NO_FEATURES)
    ok = backend.add_keyframe(0.3, backend.new_pim(), NO_FEATURES)
    assert not ok and backend.resets == 1 and not backend.healthy()
    assert np.all(np.isfinite(backend.nav.pose().matrix()))
    np.testing.assert_allclose(backend.nav.position(), [0, 0, 1.5], atol=1e-3)
    # it carries on from there
    assert backend.add_keyframe(0.6, _hover_pim(backend, 0.3), NO_FEATURES)


def test_non_finite_imu_never_reaches_the_output():
    backend = _started_backend()
    pim = backend.new_pim()
    for _ in range(20):
        pim.integrateMeasurement(np.array([np.nan, 0.0, GRAVITY]), np.zeros(3), 0.005)
    assert not backend.add_keyframe(0.1, pim, NO_FEATURES)
    assert backend.resets == 1
    assert np.all(np.isfinite(backend.nav.pose().matrix()))
    assert np.all(np.isfinite(backend.nav.velocity()))


def test_gross_outliers_do_not_break_the_estimate(flight):
    """A fifth of the features replaced by random pixels every frame: the estimate stays
    accurate (the smart factors' outlier rejection and the IMU carry it)."""
    est = make_estimator(flight)
    base = est.frontend
    rng = np.random.default_rng(5)

    class Corrupt:
        def process(self, *args, **kwargs):
            frame = base.process(*args, **kwargs)
            bad = rng.random(len(frame.ids)) < 0.2
            frame.uv[bad] = rng.uniform([0, 0], [752, 480], (bad.sum(), 2))
            frame.u_right[bad] = frame.uv[bad, 0] - rng.uniform(1, 50, bad.sum())
            return frame
    est.frontend = Corrupt()
    times, states, statuses = run_estimator(est, flight, 8.0)
    assert np.all(np.isfinite(states))
    assert np.sqrt(np.mean(position_errors(flight, times, states) ** 2)) < 0.08


def test_marginals_grow_without_vision_and_a_reset_clears_them():
    """IMU factors alone: the newest keyframe's position marginal widens keyframe by keyframe
    (dead reckoning); after a reset it is unknown (None), never the old one."""
    backend = _started_backend()
    stds = []
    for k in range(1, 5):
        assert backend.add_keyframe(0.3 * k, _hover_pim(backend, 0.3), NO_FEATURES)
        cov = backend.pose_covariance
        assert cov.shape == (6, 6) and np.allclose(cov, cov.T, atol=1e-12)
        assert np.all(np.linalg.eigvalsh(cov) > 0)
        stds.append(np.sqrt(np.diag(cov)[3:6]))
        assert backend.velocity_covariance.shape == (3, 3)
    assert np.all(np.diff(np.array(stds), axis=0) > 0)
    backend.add_keyframe(1.2, backend.new_pim(), NO_FEATURES)       # reset
    assert backend.resets == 1 and backend.pose_covariance is None


def test_body_covariance_is_the_imu_marginal_carried_through_the_mount():
    """The body's pose is T_WI T_IB: perturb the IMU pose by xi_I on the right and read the
    body's right perturbation xi_B = Log(T_WB^-1 T_WB'); the linear map must be the one the
    estimator applies to the marginal."""
    _, _, rig = scenario_stereo()
    R_BI = gtsam.Rot3.RzRyRx(0.1, -0.2, 0.3)
    T_BI = gtsam.Pose3(R_BI, [0.03, -0.01, 0.1])
    est = VioEstimator(rig, VioParams(), T_BI=T_BI.matrix())
    T_WI = gtsam.Pose3(gtsam.Rot3.RzRyRx(0.2, 0.1, -1.0), [1.0, 2.0, 3.0])
    T_WB = T_WI.compose(T_BI.inverse())
    J = np.zeros((6, 6))
    for i in range(6):
        xi = np.zeros(6)
        xi[i] = 1e-6
        moved = T_WI.compose(gtsam.Pose3.Expmap(xi)).compose(T_BI.inverse())
        J[:, i] = gtsam.Pose3.Logmap(T_WB.between(moved)) / 1e-6
    Sigma_I = np.diag([1e-4, 4e-4, 9e-4, 1e-2, 4e-2, 9e-2])
    Sigma_I[0, 4] = Sigma_I[4, 0] = 5e-4
    est.backend.pose_covariance, est.backend.velocity_covariance = Sigma_I, np.eye(3)
    np.testing.assert_allclose(est.body_covariances()["pose_covariance"], J @ Sigma_I @ J.T,
                               rtol=1e-5, atol=1e-12)
