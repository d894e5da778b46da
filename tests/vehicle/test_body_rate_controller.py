"""The mixer and its PX4-style desaturation (pure), against the allocation matrix."""

import numpy as np

from vioquad_drake.vehicle.body_rate_controller import allocation_matrix, mix

XY = np.array([[1, -1], [-1, 1], [1, 1], [-1, -1]]) * 0.25 / np.sqrt(2)
A = allocation_matrix(XY, 0.016, [-1, -1, 1, 1])
A_INV = np.linalg.inv(A)


def test_unsaturated_wrench_is_reproduced_exactly():
    wrench = np.array([14.7, 0.3, -0.2, 0.02])
    f = mix(wrench[0], wrench[1:], A_INV, 7.0)
    np.testing.assert_allclose(A @ f, wrench, atol=1e-12)


def test_geometry_of_the_allocation():
    # Front rotors (x > 0) pushing harder pitch the nose up: negative pitch torque about y.
    f = np.array([2.0, 1.0, 2.0, 1.0])   # FR, RL, FL, RR
    assert (A @ f)[2] < 0
    # Left rotors (y > 0) pushing harder roll right: positive torque about x.
    f = np.array([1.0, 2.0, 2.0, 1.0])
    assert (A @ f)[1] > 0


def test_saturation_keeps_roll_pitch_and_limits():
    # Ask for far more roll than the rotors can give at high collective.
    f = mix(27.0, np.array([3.0, 0.0, 0.1]), A_INV, 7.0)
    assert np.all(f >= 0) and np.all(f <= 7.0)
    achieved = A @ f
    assert achieved[1] > 0.9 * (7.0 * 2 * XY[:, 1].max())   # roll authority used fully
    assert abs(achieved[2]) < 1e-9                            # no pitch introduced


def test_yaw_gives_way_first():
    f = mix(27.5, np.array([0.0, 0.0, 0.5]), A_INV, 7.0)
    achieved = A @ f
    assert np.all(f <= 7.0 + 1e-12)
    assert achieved[0] > 27.0 - 1e-9          # thrust kept
    assert 0 <= achieved[3] < 0.5             # yaw reduced


def test_zero_thrust_gives_zero_rotors():
    np.testing.assert_allclose(mix(0.0, np.zeros(3), A_INV, 7.0), 0.0)
