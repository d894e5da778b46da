"""Closed loop on SimVehicle (MultibodyPlant rigid body, motor lag, PX4-like rate loop):
the MPC mode of Pampc against the geometric baseline on the default landing plan."""

import dataclasses

import numpy as np
import pytest

from vioquad_drake.config.wind_config import AeroConfig
from vioquad_drake.control.geometric_controller import GeometricController
from vioquad_drake.control.pampc import Pampc

from tests.pampc_harness import (CAMERA, LANDING_START, SCENARIO, default_landing_reference,
                                 fly_sim_vehicle)


def tracking_rms(reference, t, states) -> float:
    x_d, _ = reference.sample_many(t)
    return float(np.sqrt(np.mean(np.sum((states[:, 0:3] - x_d[:, 0:3]) ** 2, axis=1))))


# The thesis's comparison is on the bare rigid body: without drag. Moving through still air
# the drag (up to 0.3 N on this plan) is a disturbance that changes with the speed, which the
# MPC's model lacks and its constant-disturbance observer follows only in part: with drag the
# MPC tracks this plan to 4.0 mm (7.1 mm with the observer off), the geometric controller to
# 3.4 mm; without drag the observer costs the MPC a little (1.7 mm, geometric 1.4 mm). A drag
# term in the MPC's model would be the fix.
BARE = dataclasses.replace(SCENARIO, vehicle=dataclasses.replace(
    SCENARIO.vehicle, aero=AeroConfig(rotor_drag_coefficient=0.0, body_drag=[0.0, 0.0, 0.0])))


@pytest.fixture(scope="module")
def landing_runs():
    reference = default_landing_reference()
    runs = {}
    for name, make in {
        # The thesis's MPC: no disturbance observer.
        "mpc": lambda p: Pampc(SCENARIO.controller.pampc, p.tau_max, CAMERA, perception=False,
                               disturbance_time_constant=0.0),
        "geometric": lambda p: GeometricController(SCENARIO.controller.geometric, p.tau_max),
    }.items():
        t, x, u, controller = fly_sim_vehicle(make, reference, LANDING_START, scenario=BARE)
        runs[name] = dict(rms=tracking_rms(reference, t, x), controls=u, controller=controller)
    return runs


@pytest.mark.slow      # by CPU time: make test-fast leaves it out
def test_mpc_tracks_the_landing_plan_on_the_rigid_body_within_5_cm(landing_runs):
    run = landing_runs["mpc"]
    assert run["rms"] < 0.05
    pb = run["controller"].problem
    u = run["controls"]
    assert np.all(np.isfinite(u)) and np.all(u >= pb.u_min - 1e-6) and np.all(u <= pb.u_max + 1e-6)
    controller = run["controller"]
    assert not controller.diagnostics.values(controller, "failures")


@pytest.mark.slow      # by CPU time: make test-fast leaves it out
def test_mpc_tracks_better_than_the_geometric_baseline(landing_runs):
    assert landing_runs["mpc"]["rms"] < landing_runs["geometric"]["rms"], (
        landing_runs["mpc"]["rms"], landing_runs["geometric"]["rms"])


@pytest.mark.slow      # by CPU time: make test-fast leaves it out
def test_disturbance_observer_beats_the_baseline_in_a_steady_wind():
    """A steady 2.3 m/s wind (0.66 N of drag on the 1.5 kg vehicle) from the start: the plain
    MPC (observer off) is blown off the plan (nothing integrates); with the observer (on by
    default) it tracks better than the geometric controller with its integrator."""
    wind = dataclasses.replace(SCENARIO.vehicle.wind, mean=[2.0, 1.2, 0.0])
    windy = dataclasses.replace(SCENARIO, vehicle=dataclasses.replace(SCENARIO.vehicle,
                                                                      wind=wind))
    assert windy.controller.pampc.disturbance_time_constant > 0.0
    reference = default_landing_reference()
    rms = {}
    for name, make in {
        "mpc": lambda p: Pampc(windy.controller.pampc, p.tau_max, CAMERA, perception=False,
                               disturbance_time_constant=0.0),
        "observer": lambda p: Pampc(windy.controller.pampc, p.tau_max, CAMERA,
                                    perception=False),
        "geometric": lambda p: GeometricController(windy.controller.geometric, p.tau_max),
    }.items():
        t, x, _, _ = fly_sim_vehicle(make, reference, LANDING_START, scenario=windy)
        rms[name] = tracking_rms(reference, t, x)
    assert rms["observer"] < 0.5 * rms["mpc"], rms
    assert rms["observer"] < rms["geometric"], rms
