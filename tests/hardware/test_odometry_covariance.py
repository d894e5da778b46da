"""External-vision ODOMETRY as PX4 reads it: a hand-built anisotropic covariance of the body
(GTSAM's [rotation, translation] tangent space, velocity in W) sent through MavlinkLink and
read back with pymavlink, against what the geometry says it must be in LOCAL_FRD / BODY_FRD."""

import socket
import time

import numpy as np
import pytest

from vioquad_drake.config.scenario import MavlinkConfig
from vioquad_drake.core.port_types import VioStatus
from vioquad_drake.core.rotations import yaw_to_quat
from vioquad_drake.hardware.frames_ned import upper_triangle_to_matrix
from vioquad_drake.hardware.mavlink_link import MavlinkLink, mavlink, open_connection
from vioquad_drake.hardware.mavlink_vehicle import odometry_extras


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def send_and_receive(state, status):
    port = free_port()
    receiver = open_connection(f"udpin:127.0.0.1:{port}", 1, 1)
    link = MavlinkLink(MavlinkConfig(), url=f"udpout:127.0.0.1:{port}")
    try:
        link.send_odometry(1.5, state, **odometry_extras(state, status))
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline:
            msg = receiver.recv_match(type="ODOMETRY", blocking=True, timeout=0.5)
            if msg is not None:
                return msg
        pytest.fail("no ODOMETRY arrived")
    finally:
        link.conn.close()
        receiver.close()


def state_facing_north(v_W=(0.0, 0.0, 0.0)):
    """Level, at (1, 2, 3) in W (ENU), yaw 90 deg: the body's x (forward) points north."""
    return np.concatenate([[1.0, 2.0, 3.0], v_W, yaw_to_quat(np.pi / 2), [0.0, 0.0, 0.0]])


def healthy(pose, velocity, resets=0):
    return VioStatus(initialised=True, healthy=True, resets=resets, pose_covariance=pose,
                     velocity_covariance=velocity)


def test_anisotropic_covariance_arrives_in_px4s_frames():
    # Body (FLU): translation std 1 cm forward, 5 cm left, 20 cm up; rotation std 0.01 rad
    # about x, 0.02 about y, 0.05 about z, with a roll-pitch and a roll-forward correlation.
    pose = np.diag([1e-4, 4e-4, 25e-4, 1e-4, 25e-4, 4e-2])
    pose[0, 1] = pose[1, 0] = 0.5 * 0.01 * 0.02          # rot x - rot y
    pose[0, 3] = pose[3, 0] = 0.3 * 0.01 * 0.01          # rot x - forward
    velocity_W = np.diag([9e-4, 1e-4, 4e-4])             # east, north, up
    msg = send_and_receive(state_facing_north(), healthy(pose, velocity_W, resets=3))
    assert msg.frame_id == mavlink.MAV_FRAME_LOCAL_FRD
    assert msg.child_frame_id == mavlink.MAV_FRAME_BODY_FRD
    assert msg.reset_counter == 3 and msg.estimator_type == mavlink.MAV_ESTIMATOR_TYPE_VIO
    P = upper_triangle_to_matrix(msg.pose_covariance)
    # Facing north: forward is N (x), left is W (-E, y flips sign), up is -D.
    expected = np.zeros((6, 6))
    expected[0:3, 0:3] = np.diag([1e-4, 25e-4, 4e-2])
    # Level: roll/pitch/yaw rates are the FRD body rates; FLU y and z flip sign in FRD.
    expected[3:6, 3:6] = np.diag([1e-4, 4e-4, 25e-4])
    expected[3, 4] = expected[4, 3] = -0.5 * 0.01 * 0.02
    expected[3, 0] = expected[0, 3] = 0.3 * 0.01 * 0.01  # roll - north: both keep their sign
    np.testing.assert_allclose(P, expected, rtol=1e-5, atol=1e-10)
    V = upper_triangle_to_matrix(msg.velocity_covariance)
    # BODY_FRD: forward = north, right = east, down = -up.
    np.testing.assert_allclose(V[0:3, 0:3], np.diag([1e-4, 9e-4, 4e-4]), rtol=1e-5, atol=1e-12)
    assert np.all(np.isnan(V[3:6, 3:6]))                 # the smoother has no rate marginal
    assert 1 <= msg.quality <= 100


def test_yaw_uncertainty_in_forward_flight_is_lateral_velocity_uncertainty():
    """Flying north at 2 m/s with yaw std 0.05 rad and an exact v_W: the body-axis velocity is
    uncertain only sideways, by speed * yaw std."""
    pose = np.diag([0.0, 0.0, 25e-4, 1e-6, 1e-6, 1e-6])
    msg = send_and_receive(state_facing_north(v_W=(0.0, 2.0, 0.0)),
                           healthy(pose, np.zeros((3, 3))))
    V = upper_triangle_to_matrix(msg.velocity_covariance)[0:3, 0:3]
    np.testing.assert_allclose(V, np.diag([0.0, (2.0 * 0.05) ** 2, 0.0]), atol=1e-8)


def test_quality_says_failed_unknown_or_how_good():
    state = state_facing_north()
    assert send_and_receive(state, VioStatus(initialised=True, healthy=False)).quality == -1
    unknown = send_and_receive(state, VioStatus(initialised=True, healthy=True, resets=2))
    assert unknown.quality == 0 and np.isnan(unknown.pose_covariance[0])
    assert unknown.reset_counter == 2
    tight = odometry_extras(state, healthy(np.eye(6) * 1e-6, np.eye(3)))["quality"]
    loose = odometry_extras(state, healthy(np.eye(6) * 0.25, np.eye(3)))["quality"]
    assert tight == 100 and 1 <= loose < tight
