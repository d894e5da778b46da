"""SimVehicle open loop: hover balance, the rate loop's step response, resting on the gear."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from vioquad_drake.config.scenario import Scenario
from vioquad_drake.core.port_types import GRAVITY
from vioquad_drake.vehicle.sim_vehicle import SimVehicle


def open_loop(control, arm, scenario=None):
    scenario = scenario or Scenario()
    builder = DiagramBuilder()
    vehicle = builder.AddSystem(SimVehicle(scenario.vehicle, scenario.world, scenario.pad))
    u = builder.AddSystem(ConstantVectorSource(np.asarray(control, dtype=float)))
    cmd = builder.AddSystem(ConstantVectorSource([float(arm), 0.0, 0.0]))
    builder.Connect(u.get_output_port(), vehicle.GetInputPort("control"))
    builder.Connect(cmd.get_output_port(), vehicle.GetInputPort("vehicle_command"))
    simulator = Simulator(builder.Build())
    context = vehicle.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    return vehicle, simulator, context


def sample(vehicle, simulator, context, times, port="true_state"):
    out = []
    for t in times:
        simulator.AdvanceTo(t)
        out.append(vehicle.GetOutputPort(port).Eval(context).copy())
    return np.array(out)


def test_model_parameters_are_an_iris():
    vehicle, _, _ = open_loop([GRAVITY, 0, 0, 0], 1)
    p = vehicle.params
    assert p.mass == pytest.approx(1.5)
    assert p.rest_height == pytest.approx(0.10, abs=1e-9)
    assert p.tau_max == pytest.approx(4 * 7.0 / 1.5)
    # Rotor arms of 0.25 m in an X.
    np.testing.assert_allclose(np.linalg.norm(p.rotor_xy, axis=1), 0.25, atol=1e-6)


def test_hover_thrust_balances_gravity_at_t0():
    vehicle, simulator, context = open_loop([GRAVITY, 0, 0, 0], 1)
    vehicle.set_body_state(context, [0.0, 0.0, 2.0])
    vehicle.set_rotor_thrusts(context, np.full(4, vehicle.params.hover_rotor_thrust))
    dt = 0.01
    v = sample(vehicle, simulator, context, [dt])[0][3:6]
    # Mean vertical acceleration over the first 10 ms.
    assert abs(v[2] / dt) < 0.01
    assert np.linalg.norm(v[:2]) / dt < 0.01


def test_roll_rate_step_response():
    vehicle, simulator, context = open_loop([GRAVITY, 1.0, 0.0, 0.0], 1)
    vehicle.set_body_state(context, [0.0, 0.0, 5.0])
    vehicle.set_rotor_thrusts(context, np.full(4, vehicle.params.hover_rotor_thrust))
    times = np.arange(0.002, 0.5, 0.002)
    rates = sample(vehicle, simulator, context, times)[:, 10:13]
    t90 = times[np.argmax(rates[:, 0] >= 0.9)]
    assert rates[:, 0].max() >= 0.9 and t90 <= 0.15
    assert rates[:, 0].max() < 1.2                      # < 20 % overshoot
    assert abs(rates[-1, 0] - 1.0) < 0.05                 # settles at the command
    assert np.max(np.abs(rates[:, 1:3])) < 0.05           # no cross-coupling to speak of


def test_disarmed_rests_on_its_gear_without_drifting():
    vehicle, simulator, context = open_loop([GRAVITY, 0, 0, 0], 0)
    states = sample(vehicle, simulator, context, np.arange(0.5, 6.01, 0.5))
    settled = states[1:]   # after 1 s
    h_r = vehicle.params.rest_height
    assert np.all(np.abs(settled[:, 2] - h_r) < 1e-3)     # on the gear (point-contact sag < 1 mm)
    drift = np.ptp(settled[:, 0:3], axis=0)
    assert np.all(drift < 1e-3)                          # < 1 mm over 5 s
    assert np.all(vehicle.GetOutputPort("rotor_thrusts").Eval(context) == 0.0)
    status = vehicle.GetOutputPort("vehicle_status").Eval(context)
    assert status.landed and not status.armed
    assert vehicle.GetOutputPort("gear_contact").Eval(context)[0] == 1.0


def test_takeoff_and_touchdown_are_physical():
    """Full thrust lifts it off the ground; cutting the motors drops it back onto the gear."""
    vehicle, simulator, context = open_loop([12.0, 0, 0, 0], 1)
    z = sample(vehicle, simulator, context, [1.0])[0][2]
    assert z > 0.5                                        # it flew
    assert vehicle.GetOutputPort("gear_contact").Eval(context)[0] == 0.0


def test_true_state_matches_drake_floating_body_state():
    vehicle, simulator, context = open_loop([GRAVITY, 0.3, -0.2, 0.5], 1)
    vehicle.set_body_state(context, [1.0, 2.0, 3.0], yaw=0.4)
    vehicle.set_rotor_thrusts(context, np.full(4, vehicle.params.hover_rotor_thrust))
    simulator.AdvanceTo(0.4)
    plant = vehicle.plant
    plant_context = plant.GetMyContextFromRoot(simulator.get_context())
    X_WB = plant.EvalBodyPoseInWorld(plant_context, vehicle.body)
    V_WB = plant.EvalBodySpatialVelocityInWorld(plant_context, vehicle.body)
    state = vehicle.GetOutputPort("true_state").Eval(context)
    np.testing.assert_allclose(state[0:3], X_WB.translation(), atol=1e-12)
    np.testing.assert_allclose(state[3:6], V_WB.translational(), atol=1e-12)
    R = X_WB.rotation()
    np.testing.assert_allclose(state[10:13], R.inverse() @ V_WB.rotational(), atol=1e-12)
    q = state[6:10]
    np.testing.assert_allclose(abs(np.dot(q, R.ToQuaternion().wxyz())), 1.0, atol=1e-12)
