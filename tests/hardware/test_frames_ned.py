"""ENU/FLU <-> NED/FRD: known cases from the frames' definitions, round trips, Drake's
rotations, and PX4's map projection for HIL_STATE_QUATERNION."""

import numpy as np
import pytest
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RollPitchYaw, RotationMatrix

from vioquad_drake.hardware import frames_ned as f


def quat(R):
    q = RotationMatrix(R).ToQuaternion()
    return np.array([q.w(), q.x(), q.y(), q.z()])


def same_rotation(q1, q2):
    return np.allclose(RotationMatrix(Quaternion(q1 / np.linalg.norm(q1))).matrix(),
                       RotationMatrix(Quaternion(q2 / np.linalg.norm(q2))).matrix(), atol=1e-12)


def test_vectors_known_cases():
    np.testing.assert_array_equal(f.enu_to_ned([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0])   # N=y E=x D=-z
    np.testing.assert_array_equal(f.ned_to_enu([2.0, 1.0, -3.0]), [1.0, 2.0, 3.0])
    # Rolling right is +p in both; pitching nose up is -q_FLU = +q_FRD; yaw left is -r_FRD.
    np.testing.assert_array_equal(f.flu_to_frd([0.1, 0.2, 0.3]), [0.1, -0.2, -0.3])
    # At rest the accelerometer reads +g up: +z in FLU, -z in FRD (PX4's HIGHRES_IMU).
    np.testing.assert_array_equal(f.flu_to_frd([0.0, 0.0, 9.81]), [0.0, 0.0, -9.81])
    rows = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    np.testing.assert_array_equal(f.enu_to_ned(rows), [[0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])


@pytest.mark.parametrize("yaw_enu, yaw_ned", [(0.0, np.pi / 2), (np.pi / 2, 0.0),
                                              (np.pi, -np.pi / 2), (0.3, np.pi / 2 - 0.3)])
def test_level_attitudes_map_heading_east_to_north(yaw_enu, yaw_ned):
    """Yaw is counter-clockwise from east in ENU, clockwise from north in NED."""
    q_WB = quat(RollPitchYaw(0, 0, yaw_enu).ToRotationMatrix().matrix())
    q_NF = f.quat_enu_flu_to_ned_frd(q_WB)
    assert same_rotation(q_NF, quat(RollPitchYaw(0, 0, yaw_ned).ToRotationMatrix().matrix()))


def test_nose_up_is_positive_pitch_in_frd():
    # Body nose pointing north and 0.2 rad up: in ENU that is yaw 90 deg, pitch -0.2 about FLU y.
    q_WB = quat(RollPitchYaw(0.0, -0.2, np.pi / 2).ToRotationMatrix().matrix())
    rpy_ned = RollPitchYaw(RotationMatrix(Quaternion(f.quat_enu_flu_to_ned_frd(q_WB))))
    np.testing.assert_allclose(rpy_ned.vector(), [0.0, 0.2, 0.0], atol=1e-12)


def test_attitude_maps_body_vectors_consistently():
    """R_NF v_F = R_NW (R_WB v_B) for any body vector: the same physical arrow."""
    rng = np.random.default_rng(1)
    for _ in range(20):
        q_WB = rng.normal(size=4)
        q_WB /= np.linalg.norm(q_WB)
        v_B = rng.normal(size=3)
        R_WB = RotationMatrix(Quaternion(q_WB)).matrix()
        R_NF = RotationMatrix(Quaternion(f.quat_enu_flu_to_ned_frd(q_WB))).matrix()
        np.testing.assert_allclose(R_NF @ f.flu_to_frd(v_B), f.enu_to_ned(R_WB @ v_B), atol=1e-12)
        back = f.quat_ned_frd_to_enu_flu(f.quat_enu_flu_to_ned_frd(q_WB))
        assert same_rotation(back, q_WB) and back[0] >= 0


def test_state_round_trip_and_body_velocity():
    rng = np.random.default_rng(2)
    for _ in range(10):
        x = rng.normal(size=13)
        x[6:10] /= np.linalg.norm(x[6:10])
        x[6:10] *= np.sign(x[6])
        s = f.state_to_ned(x)
        back = f.ned_to_state(s.position, s.velocity, s.quaternion, s.rates)
        np.testing.assert_allclose(back, x, atol=1e-12)
        # PX4 ODOMETRY's BODY_FRD velocity back to NED.
        np.testing.assert_allclose(f.body_velocity_frd_to_ned(s.quaternion, s.velocity_body()),
                                   s.velocity, atol=1e-12)
        R_WB = RotationMatrix(Quaternion(x[6:10])).matrix()
        np.testing.assert_allclose(s.velocity_body(), f.flu_to_frd(R_WB.T @ x[3:6]), atol=1e-12)


def test_bad_quaternion_is_refused_with_a_message():
    with pytest.raises(ValueError, match="no attitude"):
        f.quat_enu_flu_to_ned_frd([0.0, 0.0, 0.0, 0.0])


def test_geodetic_projection_matches_the_earth_and_round_trips():
    home = f.GeoHome()
    lat, lon, alt = f.ned_to_geodetic([1000.0, 0.0, -5.0], home)
    # 1 km north on a 6371 km sphere is 1000 / 6371000 rad of latitude.
    assert lat - home.lat_deg == pytest.approx(np.degrees(1000.0 / f.EARTH_RADIUS_M), rel=1e-9)
    assert lon == pytest.approx(home.lon_deg, abs=1e-12) and alt == pytest.approx(493.0)
    _, lon_e, _ = f.ned_to_geodetic([0.0, 1000.0, 0.0], home)
    assert lon_e - home.lon_deg == pytest.approx(
        np.degrees(1000.0 / (f.EARTH_RADIUS_M * np.cos(np.radians(home.lat_deg)))), rel=1e-6)
    rng = np.random.default_rng(3)
    for p in rng.uniform(-200, 200, size=(20, 3)):
        np.testing.assert_allclose(f.geodetic_to_ned(*f.ned_to_geodetic(p, home), home), p,
                                   atol=1e-6)
    # HIL_STATE_QUATERNION's 1e-7 deg integers: about 1 cm.
    lat, lon, alt = f.ned_to_geodetic([3.0, 4.0, -1.0], home)
    quantised = f.geodetic_to_ned(round(lat * 1e7) * 1e-7, round(lon * 1e7) * 1e-7,
                                  round(alt * 1e3) * 1e-3, home)
    assert np.max(np.abs(quantised - [3.0, 4.0, -1.0])) < 0.012
