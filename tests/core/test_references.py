"""References: the flatness-mapped samples obey the model, and past-the-end rules hold."""

import numpy as np
import pytest

from vioquad_drake.core.port_types import GRAVITY
from vioquad_drake.core.rate_model import rate_model_dynamics
from vioquad_drake.core.references import (FigureEightReference, HoverReference,
                                           boundary_value_reference, line_reference,
                                           rest_to_rest_reference, septic_coefficients)


def numeric_derivative(ref, t, h=1e-5):
    return (ref.sample(t + h)[0] - ref.sample(t - h)[0]) / (2 * h)


@pytest.mark.parametrize("make", [
    lambda: FigureEightReference([0, 0, 1.5], length=2.0, speed=1.0, yaw=0.3),
    lambda: boundary_value_reference(0.0, 3.0, [[0, 0, 1.5], [1, 0, 0], [0, 0.5, 0], [0, 0, 0]],
                                     [[1, 1, 0.15], [0, 0, -0.3], [0, 0, 0], [0, 0, 0]],
                                     0.2, 1.2, "landing"),
])
def test_samples_satisfy_the_rate_model(make):
    """x_d' = f(x_d, u_d): the feedforward (tau, omega) is exactly what produces the motion."""
    ref = make()
    for t in np.linspace(ref.t0 + 0.1, ref.t_end - 0.1, 7):
        x, u = ref.sample(t)
        np.testing.assert_allclose(rate_model_dynamics(x, u), numeric_derivative(ref, t),
                                   atol=2e-5)


def test_septic_meets_its_boundary_conditions():
    T = 2.5
    start, end = np.array([1.0, -0.5, 0.3, 0.1]), np.array([2.0, 0.4, 0.0, -0.2])
    c = septic_coefficients(T, start, end)
    poly = np.polynomial.Polynomial(c)
    for k in range(4):
        assert poly.deriv(k)(0.0) == pytest.approx(start[k], abs=1e-10)
        assert poly.deriv(k)(T) == pytest.approx(end[k], abs=1e-10)


def test_landing_keeps_descending_past_the_end():
    ref = boundary_value_reference(0.0, 2.0, np.zeros((4, 3)) + [[0, 0, 1.5], [0] * 3, [0] * 3, [0] * 3],
                                   [[0, 0, 0.15], [0.1, 0, -0.3], [0, 0, 0], [0, 0, 0]],
                                   0.0, 0.0, "landing", v_land=0.3, pad_velocity=[0.1, 0, 0])
    x, u = ref.sample(3.0)
    np.testing.assert_allclose(x[3:6], [0.1, 0.0, -0.3], atol=1e-12)
    np.testing.assert_allclose(x[0:3], [0.1, 0.0, 0.15 - 0.3], atol=1e-9)
    assert u[0] == pytest.approx(GRAVITY)


def test_other_kinds_hold_their_final_state():
    ref = line_reference(1.0, [0, 0, 0.1], [0, 0, 1.5], 0.5, "takeoff")
    x, u = ref.sample(ref.t_end + 5.0)
    np.testing.assert_allclose(x[0:3], [0, 0, 1.5], atol=1e-12)
    np.testing.assert_allclose(x[3:6], 0.0, atol=1e-12)
    np.testing.assert_allclose(u, [GRAVITY, 0, 0, 0], atol=1e-9)
    # Before t0 it waits at the start.
    np.testing.assert_allclose(ref.sample(0.0)[0][0:3], [0, 0, 0.1], atol=1e-12)


def test_rest_to_rest_stops_at_each_waypoint():
    points = [[0, 0, 1.5], [2, 0, 1.5], [2, 1, 1.5]]
    ref = rest_to_rest_reference(0.0, points, [0.0, 0.0, 0.5], [2.0, 1.5], "search")
    np.testing.assert_allclose(ref.sample(2.0)[0][0:3], points[1], atol=1e-12)
    np.testing.assert_allclose(ref.sample(2.0)[0][3:6], 0.0, atol=1e-12)
    assert ref.duration == pytest.approx(3.5)


def test_hover_reference():
    x, u = HoverReference([1, 2, 3], yaw=np.pi / 2).sample(10.0)
    np.testing.assert_allclose(x[0:3], [1, 2, 3])
    np.testing.assert_allclose(x[6:10], [np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)], atol=1e-12)
    np.testing.assert_allclose(u, [GRAVITY, 0, 0, 0])


def test_bad_reference_arguments_are_refused():
    with pytest.raises(ValueError, match="kind"):
        HoverReference([0, 0, 1], kind="cruise")
    with pytest.raises(ValueError, match="durations"):
        rest_to_rest_reference(0.0, [[0, 0, 0], [1, 0, 0]], [0, 0], [0.0], "search")
