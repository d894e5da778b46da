"""The air's force on the vehicle: rotor drag (Martin & Salaun) and quadratic body drag,
against closed forms and the force balance of a vehicle hovering in a steady wind."""

import math

import numpy as np
import pytest
from pydrake.multibody.tree import BodyIndex
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource
from scipy.optimize import fsolve

from vioquad_drake.config.scenario import Scenario
from vioquad_drake.config.wind_config import AeroConfig, TurbulenceConfig, WindConfig
from vioquad_drake.control.geometric_controller import GeometricController
from vioquad_drake.core.port_types import GRAVITY
from vioquad_drake.core.references import HoverReference
from vioquad_drake.core.rotations import quat_to_rotation
from vioquad_drake.vehicle.sim_vehicle import SimVehicle, rotor_poses
from vioquad_drake.vehicle.wind_force import WindForce

from tests.closed_loop import fly_reference

C_ROTOR = 8.06428e-5        # N / (rad/s * m/s), PX4's Gazebo iris
K_T = 5.84e-6               # N / (rad/s)^2
K_BODY = np.array([0.012, 0.012, 0.03])
MASS = 1.5
OMEGA_HOVER = math.sqrt(MASS * GRAVITY / 4 / K_T)


def level_drag(v: float) -> float:
    """Horizontal drag of the level vehicle at hover thrust in a horizontal airspeed v."""
    return 4 * C_ROTOR * OMEGA_HOVER * v + K_BODY[0] * v * v


def hub_poses():
    scenario = Scenario()
    vehicle = SimVehicle(scenario.vehicle, scenario.world, scenario.pad)
    return rotor_poses(vehicle.plant, vehicle.body.model_instance())


def force_system(state, thrusts, wind):
    system = WindForce(BodyIndex(1), hub_poses(), K_T, AeroConfig())
    context = system.CreateDefaultContext()
    system.GetInputPort("plant_state").FixValue(context, state)
    system.GetInputPort("rotor_thrusts").FixValue(context, thrusts)
    system.GetInputPort("wind_velocity").FixValue(context, wind)
    return system.get_output_port().Eval(context)


def plant_state(velocity=(0.0, 0.0, 0.0), q=(1.0, 0.0, 0.0, 0.0)):
    s = np.zeros(13)
    s[0:4] = q
    s[6] = 2.0
    s[10:13] = velocity
    return s


def total_force(forces):
    return sum(f.F_Bq_W.translational() for f in forces)


def test_the_one_wrench_is_the_hub_forces_and_their_moments_plus_the_body_drag():
    """drag_wrench against the model written per hub: rotor_drag at each hub's airspeed
    (v - wind + omega x h), summed, with moments h x f about the CoM (np.cross), plus
    R (-k |v_B| v_B) from the body-axis airspeed; random attitudes, rates, thrusts and wind."""
    from vioquad_drake.vehicle.wind_force import drag_wrench, rotor_drag, rotor_speeds
    rng = np.random.default_rng(8)
    hubs_B = rng.normal(size=(4, 3)) * 0.2
    for _ in range(200):
        q = rng.normal(size=4)
        x = np.concatenate([q, rng.normal(size=3), rng.normal(size=3) * 2, rng.normal(size=3) * 3])
        thrusts, wind = rng.uniform(-1.0, 8.0, 4), rng.normal(size=3) * 4
        R = quat_to_rotation(q / np.linalg.norm(q))
        air = x[10:13] - wind
        h_W = hubs_B @ R.T
        f = rotor_drag(R, air + np.cross(x[7:10], h_W), rotor_speeds(thrusts, K_T), C_ROTOR)
        v_B = R.T @ air
        body = R @ (-K_BODY * np.linalg.norm(v_B) * v_B)
        moment, force = drag_wrench(x.tolist(), thrusts.tolist(), wind.tolist(),
                                    hubs_B.tolist(), K_T, C_ROTOR, K_BODY.tolist())
        np.testing.assert_allclose(force, f.sum(axis=0) + body, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(moment, np.cross(h_W, f).sum(axis=0), rtol=1e-12,
                                   atol=1e-12)


def test_still_air_at_rest_is_exactly_no_force():
    forces = force_system(plant_state(), np.full(4, 3.7), np.zeros(3))
    for f in forces:
        assert np.all(f.F_Bq_W.translational() == 0.0) and np.all(f.F_Bq_W.rotational() == 0.0)


def test_level_drag_is_the_closed_form():
    """Rotor drag linear in the in-plane airspeed and in the rotor speed sqrt(T / k_T), body
    drag quadratic; the wind's direction reversed reverses the force."""
    hover = np.full(4, MASS * GRAVITY / 4)
    for v in (1.0, 5.0):
        F = total_force(force_system(plant_state(), hover, np.array([v, 0.0, 0.0])))
        np.testing.assert_allclose(F, [level_drag(v), 0.0, 0.0], rtol=1e-9, atol=1e-12)
    # Four times the thrust: twice the rotor speed, twice the rotor drag.
    F4 = total_force(force_system(plant_state(), 4 * hover, np.array([5.0, 0.0, 0.0])))
    assert F4[0] == pytest.approx(2 * 4 * C_ROTOR * OMEGA_HOVER * 5 + K_BODY[0] * 25)
    # Axial airspeed (a climb through still air): no rotor drag, only the body's.
    Fz = total_force(force_system(plant_state(velocity=(0, 0, 2.0)), hover, np.zeros(3)))
    np.testing.assert_allclose(Fz, [0.0, 0.0, -K_BODY[2] * 4.0], atol=1e-12)


def open_loop(scenario, control):
    builder = DiagramBuilder()
    vehicle = builder.AddSystem(SimVehicle(scenario.vehicle, scenario.world, scenario.pad,
                                           seed=scenario.seed))
    u = builder.AddSystem(ConstantVectorSource(np.asarray(control, dtype=float)))
    cmd = builder.AddSystem(ConstantVectorSource([1.0, 0.0, 0.0]))
    builder.Connect(u.get_output_port(), vehicle.GetInputPort("control"))
    builder.Connect(cmd.get_output_port(), vehicle.GetInputPort("vehicle_command"))
    simulator = Simulator(builder.Build())
    context = vehicle.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    return vehicle, simulator, context


def test_wind_accelerates_the_vehicle_at_its_drag_over_mass():
    scenario = Scenario()
    scenario.vehicle.wind.mean = [0.0, 5.0, 0.0]
    vehicle, simulator, context = open_loop(scenario, [GRAVITY, 0, 0, 0])
    vehicle.set_body_state(context, [0.0, 0.0, 5.0])
    vehicle.set_rotor_thrusts(context, np.full(4, vehicle.params.hover_rotor_thrust))
    simulator.AdvanceTo(0.02)
    v = vehicle.GetOutputPort("true_state").Eval(context)[3:6]
    # Over 20 ms the airspeed falls by 0.4 %: the mean acceleration is D(5) / m to 1 %.
    assert v[1] / 0.02 == pytest.approx(level_drag(5.0) / MASS, rel=0.01)
    assert abs(v[0]) < 1e-3


def hover_in_wind(wind, aero=None, t_end=12.0, turbulence=None, seed=0):
    scenario = Scenario()
    scenario.seed = seed
    scenario.vehicle.wind = WindConfig(mean=list(wind), turbulence=turbulence or
                                       TurbulenceConfig())
    if aero is not None:
        scenario.vehicle.aero = aero
    ref = HoverReference([0.0, 0.0, 2.0], yaw=0.3)
    t, X, vehicle = fly_reference(
        ref, lambda veh: GeometricController(scenario.controller.geometric, veh.params.tau_max),
        t_end, scenario=scenario, start_state=dict(position=[0.0, 0.0, 2.0], yaw=0.3))
    return t, X


def equilibrium_tilt(v: float) -> float:
    """The force balance of a vehicle at rest in a horizontal wind v along +x, solved from the
    drag laws: T z_B + rotor drag + body drag = m g e_z, z_B = (-sin th, 0, cos th), equal
    rotor thrusts T / 4, airspeed a = (-v, 0, 0); body axes: x_B across the tilt at yaw 0."""
    def residual(p):
        th, T = p
        z = np.array([-math.sin(th), 0.0, math.cos(th)])
        a = np.array([-v, 0.0, 0.0])
        omega = math.sqrt(T / 4 / K_T)
        rotor = -4 * C_ROTOR * omega * (a - (a @ z) * z)
        # Body axes: z_B as above, y_B = e_y, x_B = y_B x z_B.
        R = np.column_stack([np.cross([0.0, 1.0, 0.0], z), [0.0, 1.0, 0.0], z])
        a_B = R.T @ a
        body = R @ (-K_BODY * np.linalg.norm(a_B) * a_B)
        F = T * z + rotor + body - [0.0, 0.0, MASS * GRAVITY]
        return [F[0], F[2]]
    th, _ = fsolve(residual, [0.1, MASS * GRAVITY])
    return th


@pytest.mark.slow      # by CPU time: make test-fast leaves it out
def test_equilibrium_tilt_in_a_steady_wind_is_the_force_balance():
    """Hovering in a steady 5 m/s wind the vehicle leans into it by atan(D(v) / (m g)) (to
    the small terms of the tilted rotor plane, which the exact balance includes)."""
    t, X = hover_in_wind([5.0, 0.0, 0.0])
    settled = t > 8.0
    R = quat_to_rotation(X[settled][-1, 6:10])
    tilt = math.acos(R[2, 2])
    lean = math.atan2(-R[0, 2], R[2, 2])           # towards -x: into the wind
    assert lean > 0
    assert tilt == pytest.approx(equilibrium_tilt(5.0), rel=0.01)
    assert tilt == pytest.approx(math.atan(level_drag(5.0) / (MASS * GRAVITY)), rel=0.03)
    assert math.degrees(tilt) == pytest.approx(6.1, abs=0.1)   # 1.58 N on 14.7 N
    assert np.max(np.abs(X[settled, 3:6])) < 0.01                   # at rest


def test_without_drag_the_wind_changes_nothing():
    """With the drag coefficients at zero any wind, turbulent or not, leaves the flight
    exactly the no-wind flight of the bare rigid body."""
    bare = AeroConfig(rotor_drag_coefficient=0.0, body_drag=[0.0, 0.0, 0.0])
    _, calm = hover_in_wind([0.0, 0.0, 0.0], aero=bare, t_end=2.0)
    _, windy = hover_in_wind([4.0, -3.0, 0.0], aero=bare, t_end=2.0,
                             turbulence=TurbulenceConfig(intensity="light"))
    np.testing.assert_array_equal(calm, windy)


@pytest.mark.slow      # by CPU time: make test-fast leaves it out
def test_turbulent_flight_is_reproducible_for_a_seed():
    light = TurbulenceConfig(intensity="light")
    _, a = hover_in_wind([5.0, 0.0, 0.0], t_end=2.0, turbulence=light, seed=4)
    _, b = hover_in_wind([5.0, 0.0, 0.0], t_end=2.0, turbulence=light, seed=4)
    _, c = hover_in_wind([5.0, 0.0, 0.0], t_end=2.0, turbulence=light, seed=5)
    np.testing.assert_array_equal(a, b)
    assert np.max(np.abs(a[:, 0:3] - c[:, 0:3])) > 1e-3
