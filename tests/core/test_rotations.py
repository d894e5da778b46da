"""Rotations and quaternions (core/rotations.py) against Drake's RotationMatrix, Quaternion,
AngleAxis and RollPitchYaw, and against the definitions (cross product, exp of a sum)."""

import numpy as np
import pytest
from pydrake.common.eigen_geometry import AngleAxis, Quaternion
from pydrake.math import RollPitchYaw, RotationMatrix

from vioquad_drake.core.rotations import (aligned_reference_quaternions, continuous_quaternions,
                                          nearest_rotation, quat_from_rotation_matrix,
                                          quat_multiply, quat_to_rotation, quat_to_yaw, rot_exp,
                                          rot_log, rotation_matrix, rotation_to_quat, rotation_yaw,
                                          skew, so3_left_jacobian, unit_quaternion, yaw_to_quat)


def random_quaternions(rng, n):
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def drake_matrix(q):
    return RotationMatrix(Quaternion(q)).matrix()


def test_quat_to_rotation_matches_drake_one_by_one_and_batched():
    q = random_quaternions(np.random.default_rng(0), 20)
    expected = np.array([drake_matrix(qi) for qi in q])
    for qi, R in zip(q, expected):
        np.testing.assert_allclose(quat_to_rotation(qi), R, atol=1e-12)
    np.testing.assert_allclose(quat_to_rotation(q.reshape(4, 5, 4)), expected.reshape(4, 5, 3, 3),
                               atol=1e-12)


def test_hamilton_product_composes_rotations_like_drake():
    rng = np.random.default_rng(1)
    p, q = random_quaternions(rng, 10), random_quaternions(rng, 10)
    pq = quat_multiply(p, q)
    for i in range(10):
        np.testing.assert_allclose(quat_to_rotation(pq[i]),
                                   drake_matrix(p[i]) @ drake_matrix(q[i]), atol=1e-12)
        np.testing.assert_allclose(pq[i], Quaternion(p[i]).multiply(Quaternion(q[i])).wxyz(),
                                   atol=1e-12)


def test_rotation_to_quat_matches_drake_on_every_branch():
    """Shepperd's four branches, including rotations by pi about each axis."""
    rng = np.random.default_rng(5)
    axes = [np.eye(3)[i] for i in range(3)] + list(rng.normal(size=(20, 3)))
    angles = [np.pi, np.pi - 1e-7, 2.5, 0.3, 1e-9]
    mats, expected = [], []
    for axis in axes:
        for angle in angles:
            R = RotationMatrix(AngleAxis(angle, axis / np.linalg.norm(axis)))
            mats.append(R.matrix())
            q = R.ToQuaternion().wxyz()
            expected.append(q if q[0] >= 0 else -q)
    q = rotation_to_quat(np.array(mats))
    # Same rotation (q and -q are one rotation when w = 0) and unit norm.
    np.testing.assert_allclose(np.abs(np.sum(q * np.array(expected), axis=1)), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    assert np.all(q[:, 0] >= 0)
    # Drake's own conversion gives the same one-signed quaternion.
    np.testing.assert_allclose(q[[3, 13, 27]], [quat_from_rotation_matrix(mats[i])
                                                for i in (3, 13, 27)], atol=1e-12)
    # One matrix at a time (a path of its own) gives the same on every branch.
    one = np.array([rotation_to_quat(m)[0] for m in mats])
    np.testing.assert_allclose(np.abs(np.sum(one * np.array(expected), axis=1)), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(one, axis=1), 1.0, atol=1e-12)
    assert np.all(one[:, 0] >= 0)


@pytest.mark.parametrize("rpy", [(0.0, 0.0, 0.4), (0.3, -0.2, 2.9), (-0.5, 0.7, -3.0),
                                 (0.1, 1.2, 1.0)])
def test_yaw_is_drakes_z_y_x_yaw(rpy):
    R = RotationMatrix(RollPitchYaw(*rpy))
    q = R.ToQuaternion().wxyz()
    assert quat_to_yaw(q) == pytest.approx(rpy[2], abs=1e-12)
    assert rotation_yaw(R.matrix()) == pytest.approx(rpy[2], abs=1e-12)
    level = RotationMatrix(RollPitchYaw(0.0, 0.0, rpy[2])).matrix()
    np.testing.assert_allclose(quat_to_rotation(yaw_to_quat(rpy[2])), level, atol=1e-12)


def test_skew_is_the_cross_product():
    rng = np.random.default_rng(2)
    for v, u in rng.normal(size=(5, 2, 3)):
        np.testing.assert_allclose(skew(v) @ u, np.cross(v, u), atol=1e-12)


def test_exp_and_log_match_drakes_angle_axis():
    rng = np.random.default_rng(3)
    for w in rng.normal(size=(5, 3)):
        angle = np.linalg.norm(w)
        np.testing.assert_allclose(rot_exp(w), RotationMatrix(AngleAxis(angle, w / angle)).matrix(),
                                   atol=1e-12)
        if angle < np.pi:
            np.testing.assert_allclose(rot_log(rot_exp(w)), w, atol=1e-9)


@pytest.mark.parametrize("scale", [1.0, 1e-10])
def test_left_jacobian_is_the_first_order_exp_of_a_sum(scale):
    """exp(phi + d) = exp(J_l(phi) d) exp(phi) to first order in d."""
    rng = np.random.default_rng(4)
    phi = scale * rng.normal(size=3)
    J = so3_left_jacobian(phi)
    for d in 1e-6 * np.eye(3):
        # Drake's log here: OpenCV's Rodrigues rounds rotations below ~1e-5 rad to zero.
        lhs = RotationMatrix(rot_exp(phi + d) @ rot_exp(phi).T).ToAngleAxis()
        np.testing.assert_allclose(lhs.angle() * lhs.axis(), J @ d, atol=1e-11)


def test_nearest_rotation_is_orthonormal_and_close():
    rng = np.random.default_rng(6)
    R = RotationMatrix(RollPitchYaw(0.3, -0.4, 1.1)).matrix()
    np.testing.assert_allclose(nearest_rotation(R), R, atol=1e-12)
    drifted = nearest_rotation(R + 1e-3 * rng.normal(size=(3, 3)))
    np.testing.assert_allclose(drifted.T @ drifted, np.eye(3), atol=1e-12)
    assert np.linalg.det(drifted) == pytest.approx(1.0, abs=1e-12)
    assert np.max(np.abs(drifted - R)) < 5e-3
    # A reflection has no rotation at Frobenius distance zero; the answer is still proper.
    assert np.linalg.det(nearest_rotation(R @ np.diag([1.0, 1.0, -1.0]))) > 0


def test_drake_backed_conversions_normalise_and_refuse_a_null_quaternion():
    q = random_quaternions(np.random.default_rng(7), 1)[0]
    np.testing.assert_allclose(rotation_matrix(3.0 * q).matrix(), drake_matrix(q), atol=1e-12)
    np.testing.assert_allclose(unit_quaternion(-2.0 * q).wxyz(), -q, atol=1e-12)
    back = quat_from_rotation_matrix(rotation_matrix(-q))
    assert back[0] >= 0
    np.testing.assert_allclose(back, q if q[0] >= 0 else -q, atol=1e-12)
    for bad in ([0.0, 0.0, 0.0, 0.0], [np.nan, 0.0, 0.0, 1.0]):
        with pytest.raises(ValueError, match="no attitude"):
            unit_quaternion(bad)


def test_sign_alignment_keeps_each_rotation_and_makes_neighbours_agree():
    rng = np.random.default_rng(8)
    q = random_quaternions(rng, 30)
    # A smooth sequence with random signs, as the w >= 0 flatness output has past yaw = pi.
    smooth = np.array([RotationMatrix(RollPitchYaw(0.1, 0.0, yaw)).ToQuaternion().wxyz()
                       for yaw in np.linspace(0.0, 4 * np.pi, 30)])
    signs = np.where(rng.random(30) < 0.5, -1.0, 1.0)
    fixed = continuous_quaternions(smooth * signs[:, None])
    assert np.all(np.sum(fixed[1:] * fixed[:-1], axis=1) > 0)
    np.testing.assert_allclose(np.abs(np.sum(fixed * smooth, axis=1)), 1.0, atol=1e-12)
    aligned = aligned_reference_quaternions(q, -q * signs[:, None])
    assert np.all(np.sum(aligned * q, axis=1) > 0)
    np.testing.assert_allclose(np.abs(aligned), np.abs(q), atol=0)
