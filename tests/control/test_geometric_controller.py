"""The geometric controller closing the loop on SimVehicle (rigid body, rate loop, motors)."""

import numpy as np
import pytest

from vioquad_drake.config.scenario import Scenario
from vioquad_drake.control.geometric_controller import (GeometricController, GeometricGains,
                                                        geometric_control)
from vioquad_drake.core.port_types import GRAVITY
from vioquad_drake.core.references import FigureEightReference, HoverReference

from tests.closed_loop import fly_reference


def make_geometric(vehicle):
    return GeometricController(Scenario().controller.geometric, vehicle.params.tau_max)


@pytest.mark.slow      # by CPU time: make test-fast leaves it out
def test_hover_holds_altitude_in_turbulence():
    ref = HoverReference([0.5, -0.3, 1.5], yaw=0.4)
    scenario = Scenario()
    scenario.vehicle.wind.mean = [2.0, 0.0, 0.0]                 # m/s
    scenario.vehicle.wind.turbulence.sigma = 0.5                 # m/s horizontal RMS
    t, X, _ = fly_reference(ref, make_geometric, 6.0, scenario=scenario,
                            start_state=dict(position=[0.55, -0.3, 1.45], yaw=0.4))
    after = t > 1.0
    rms_z = np.sqrt(np.mean((X[after, 2] - 1.5) ** 2))
    assert rms_z < 0.01
    horizontal = np.linalg.norm(X[after, 0:2] - [0.5, -0.3], axis=1)
    assert np.max(horizontal) < 0.1               # the turbulence does push it around a little


@pytest.mark.slow      # by CPU time: make test-fast leaves it out
def test_steady_wind_is_rejected_by_the_integrator():
    """In a steady 5 m/s wind (1.58 N of drag, a 6 degree lean) the error is far beyond the
    integrator's clip radius at first; integrating always, the integral still takes up the
    whole drag: the hover error falls below 1 cm."""
    ref = HoverReference([0.0, 0.0, 2.0], yaw=0.0)
    scenario = Scenario()
    scenario.vehicle.wind.mean = [5.0, 0.0, 0.0]
    t, X, _ = fly_reference(ref, make_geometric, 15.0, scenario=scenario)
    err = np.linalg.norm(X[:, 0:3] - [0.0, 0.0, 2.0], axis=1)
    assert np.max(err) > 0.05                     # the wind did blow it off at first
    assert np.max(err[t > 12.0]) < 0.01


def test_settles_from_an_offset():
    ref = HoverReference([0.5, -0.3, 1.5], yaw=0.4)
    t, X, _ = fly_reference(ref, make_geometric, 5.0,
                            start_state=dict(position=[0.8, -0.1, 1.2], yaw=0.2))
    assert np.linalg.norm(X[-1, 0:3] - [0.5, -0.3, 1.5]) < 0.01
    assert np.max(X[:, 2]) < 1.5 + 0.1 * 0.3      # < 10 % overshoot of the 0.3 m climb


@pytest.mark.slow      # by CPU time: make test-fast leaves it out
def test_figure_eight_is_tracked():
    ref = FigureEightReference([0.0, 0.0, 1.5], length=2.0, speed=1.0, laps=2)
    t, X, _ = fly_reference(ref, make_geometric, ref.t_end)
    desired = ref.sample_many(t)[0][:, 0:3]
    speed = np.linalg.norm(ref.sample_many(t)[0][:, 3:6], axis=1)
    assert abs(np.mean(speed) - 1.0) < 0.02               # it is a 1 m/s figure-eight
    assert np.ptp(desired[:, 0]) > 1.99                    # of 2 m
    err = np.linalg.norm(X[:, 0:3] - desired, axis=1)
    assert np.sqrt(np.mean(err[t > 1.0] ** 2)) < 0.05


def test_commands_are_bounded_and_finite():
    gains = GeometricGains.from_config(Scenario().controller.geometric, 18.7)
    state = np.concatenate([[0, 0, 1], [0, 0, 0], [1, 0, 0, 0], [0, 0, 0]]).astype(float)
    x_d = np.concatenate([[50.0, -40.0, 30.0], [0, 0, 0], [1, 0, 0, 0]])  # absurdly far away
    u, _ = geometric_control(state, x_d, np.array([GRAVITY, 0, 0, 0]), np.zeros(3), np.zeros(3),
                             gains, 0.01)
    assert np.all(np.isfinite(u))
    assert 2.0 <= u[0] <= 18.7
    assert np.all(np.abs(u[1:3]) <= 3.0) and abs(u[3]) <= 1.0
