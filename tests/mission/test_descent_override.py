"""DescentOverride: levels and sinks in fallback_descend, passes the controller through otherwise."""

import numpy as np
import pytest
from pydrake.math import RollPitchYaw, RotationMatrix

from vioquad_drake.core.port_types import GRAVITY, mode_code
from vioquad_drake.mission.descent_override import (DescentOverride, drag_airspeed_W,
                                                    level_descent_control)


def test_level_descent_control():
    q = RotationMatrix(RollPitchYaw(0.3, -0.2, 1.0)).ToQuaternion().wxyz()
    x = np.concatenate([[0, 0, 1], [0, 0, 0], q, [0, 0, 0]])
    u = level_descent_control(x, 0.2, (2.0, 18.0), np.array([3, 3, 1.0]))
    # Rolled right (+roll) -> roll back (negative x rate); pitched nose up (-pitch) -> +y rate.
    assert u[1] < 0 and u[2] > 0
    assert abs(u[3]) < 0.2                       # yaw is kept, not levelled
    assert u[0] < GRAVITY / np.cos(0.3) / np.cos(0.2)   # wants to sink (v_z = 0 > -0.2)


def test_descent_override_only_in_fallback():
    system = DescentOverride(0.2, (2.0, 18.0), [3, 3, 1.0])
    context = system.CreateDefaultContext()
    system.GetInputPort("control").FixValue(context, [11.0, 0.1, 0.2, 0.3])
    x = np.concatenate([[0, 0, 1], [0, 0, -0.2], [1, 0, 0, 0], [0, 0, 0]])
    system.GetInputPort("state_estimate").FixValue(context, x)
    system.GetInputPort("mode").FixValue(context, [mode_code("landing")])
    np.testing.assert_array_equal(system.get_output_port().Eval(context), [11.0, 0.1, 0.2, 0.3])
    system.GetInputPort("mode").FixValue(context, [mode_code("fallback_descend")])
    u = system.get_output_port().Eval(context)
    assert u[0] == pytest.approx(GRAVITY)        # level and already sinking at 0.2 m/s
    np.testing.assert_allclose(u[1:], 0.0, atol=1e-12)


def vertical_descent(z0, vz0, vz_error, t_end=20.0, dt=0.005, lag=0.03, rest_height=0.12):
    """A point mass flown by level_descent_control on a v_z estimate off by vz_error, thrust
    through a first-order motor lag; returns (touchdown speed, the command on the gear)."""
    z, vz, tau = z0, vz0, GRAVITY
    for _ in range(int(t_end / dt)):
        x = np.concatenate([[0, 0, z], [0, 0, vz + vz_error], [1, 0, 0, 0], [0, 0, 0]])
        command = level_descent_control(x, 0.2, (2.0, 18.0), np.array([3, 3, 1.0]))[0]
        tau += (command - tau) * dt / lag
        vz += (tau - GRAVITY) * dt
        z += vz * dt
        if z <= rest_height:
            x[5] = vz_error                      # on the gear: true v_z = 0
            return -vz, level_descent_control(x, 0.2, (2.0, 18.0), np.array([3, 3, 1.0]))[0]
    raise AssertionError("never touched down")


@pytest.mark.parametrize("z0, vz0", [(3.0, 0.0), (0.6, -1.0)])
@pytest.mark.parametrize("vz_error", [-0.05, 0.0, 0.05])
def test_touchdown_is_slow_from_any_height(z0, vz0, vz_error):
    from vioquad_drake.mission.touchdown import TouchdownParams, touchdown_step
    speed, on_gear = vertical_descent(z0, vz0, vz_error)
    assert speed <= 0.5
    if z0 >= 1.0:                                # settled: v_d plus the estimate's error
        assert speed == pytest.approx(0.2 + vz_error, abs=0.02)
    # On the gear the command is below 0.95 g: the supervisor's contact test sees it (with the
    # estimate's v_z near zero), not only the vehicle's landed flag.
    if abs(vz_error) < 0.05:
        params = TouchdownParams(rest_height=0.12)
        timer = 0.0
        for _ in range(int(params.hold_time / 0.01) + 1):
            timer, touched = touchdown_step(timer, 0.01, vz_error, on_gear, 0.12, params)
        assert touched


def fly_sideways(measure, t_end=8.0, dt=0.01, tilt_error_deg=0.0, mu=0.17, v0=1.0):
    """A rigid body flown by the law (thrust along body z, body rates as commanded, rotor drag
    -mu v in the rotor plane), its attitude estimate tilted by `tilt_error_deg` about x from
    the truth (a Mahony filter's error). `measure(x, f_B)`: the velocity the law damps (None:
    level only). Returns the true state at the end."""
    from vioquad_drake.core.rotations import quat_to_rotation, rot_exp, rotation_to_quat
    from vioquad_drake.mission.descent_override import damp_step
    x = np.zeros(13)
    x[2], x[3], x[6] = 3.0, v0, 1.0
    R_err = rot_exp([np.radians(tilt_error_deg), 0.0, 0.0])
    damp = np.zeros(4)
    f_B = np.array([0.0, 0.0, GRAVITY])
    for _ in range(int(t_end / dt)):
        R = quat_to_rotation(x[6:10] / np.linalg.norm(x[6:10]))
        estimate = x.copy()
        estimate[6:10] = rotation_to_quat(R_err @ R)[0]
        v = measure(estimate, f_B)
        if v is not None:
            damp = damp_step(damp, v, dt)
        u = level_descent_control(estimate, 0.2, (0.0, 20.0), np.full(3, 3.0),
                                  damp=damp if v is not None else None)
        f_B = rigid_body_step(x, u, rotor_plane_drag(x, np.zeros(3), mu), dt)
    return x


def rotor_plane_drag(x, wind, mu, body_drag=0.0):
    """The drag per mass in body axes (rotor plane only): rotor -mu v_air, body quadratic."""
    from vioquad_drake.core.rotations import quat_to_rotation
    R = quat_to_rotation(x[6:10] / np.linalg.norm(x[6:10]))
    air_B = R.T @ (x[3:6] - wind)
    drag_B = -mu * air_B - body_drag * np.linalg.norm(air_B[0:2]) * air_B
    drag_B[2] = 0.0
    return drag_B


def rigid_body_step(x, u, drag_B, dt):
    """x (13) advanced in place by [thrust per mass, body rates] u with drag_B; returns the
    specific force the accelerometer reads (body axes)."""
    from vioquad_drake.core.rotations import quat_multiply, quat_to_rotation
    R = quat_to_rotation(x[6:10] / np.linalg.norm(x[6:10]))
    f_B = np.array([0.0, 0.0, u[0]]) + drag_B
    x[0:3] += x[3:6] * dt
    x[3:6] += (R @ f_B - [0.0, 0.0, GRAVITY]) * dt
    w = np.asarray(u[1:4]) * dt
    angle = np.linalg.norm(w)
    if angle > 0:
        dq = np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * w / angle])
        x[6:10] = quat_multiply(x[6:10], dq)
    return f_B


def test_damping_a_measured_velocity_stops_a_sideways_drift():
    """From 1 m/s sideways: level-only keeps drifting (drag alone slows it slowly); damped on
    a measured velocity, the drift is gone, and it still sinks at the descent speed."""
    level = fly_sideways(lambda x, f: None, t_end=5.0)
    assert abs(level[3]) > 0.3
    damped = fly_sideways(lambda x, f: x[3:5], t_end=5.0)
    assert np.linalg.norm(damped[3:5]) < 0.1
    assert abs(damped[5] + 0.2) < 0.05


def test_without_the_pad_the_rotor_drag_airspeed_holds_a_tilted_attitude_estimate():
    """A 6 deg attitude-estimate error: level-only settles at g tan(6 deg) / mu sideways
    (6 m/s); damping the airspeed the accelerometer's drag shows (and its integral) holds it
    near zero."""
    from vioquad_drake.core.rotations import quat_to_rotation
    from vioquad_drake.mission.descent_override import drag_airspeed_W
    mu = 0.17
    level = fly_sideways(lambda x, f: None, t_end=20.0, tilt_error_deg=6.0, mu=mu, v0=0.0)
    assert np.linalg.norm(level[3:5]) > 2.0
    drag = lambda x, f: drag_airspeed_W(f, quat_to_rotation(x[6:10]), mu)
    held = fly_sideways(drag, t_end=20.0, tilt_error_deg=6.0, mu=mu, v0=0.0)
    assert np.linalg.norm(held[3:5]) < 0.15


def test_drag_per_mass_matches_the_rotor_drag_at_hover():
    from vioquad_drake.mission.descent_override import drag_per_mass
    from vioquad_drake.vehicle.wind_force import rotor_drag
    m, k_f, c = 1.5, 5.84e-6, 8.06428e-5
    omega = np.sqrt(m * GRAVITY / 4 / k_f)
    F = rotor_drag(np.eye(3), np.tile([1.0, 0.0, 0.0], (4, 1)), np.full(4, omega), c)
    assert drag_per_mass(m, k_f, c) == pytest.approx(-np.sum(F[:, 0]) / m, rel=1e-9)


@pytest.mark.parametrize("source, leans", [(2, True), (1, True), (0, False)])
def test_the_drag_damping_acts_only_on_the_fallbacks_own_state(source, leans):
    """The system in fallback_descend, level, its accelerometer showing the drag of 1 m/s of
    airspeed along +x: on the fallback's state (inertial, pad-relative) it leans back (-x);
    on the primary's (a VIO that came back) it does not trust the attitude and stays level."""
    from pydrake.systems.analysis import Simulator
    from vioquad_drake.mission.descent_override import drag_per_mass
    mu = drag_per_mass(1.5, 5.84e-6, 8.06428e-5)
    system = DescentOverride(0.2, (0.0, 20.0), np.full(3, 3.0), mu=mu)
    context = system.CreateDefaultContext()
    state = np.zeros(13)
    state[2], state[6] = 2.0, 1.0
    system.GetInputPort("control").FixValue(context, [GRAVITY, 0.0, 0.0, 0.0])
    system.GetInputPort("mode").FixValue(context, [mode_code("fallback_descend")])
    system.GetInputPort("state_estimate").FixValue(context, state)
    system.GetInputPort("source").FixValue(context, [source])
    system.GetInputPort("imu").FixValue(context, [-mu * 1.0, 0.0, GRAVITY, 0.0, 0.0, 0.0])
    simulator = Simulator(system, context)
    simulator.AdvanceTo(1.0)
    u = system.GetOutputPort("control").Eval(context)
    # leaning back toward -x from level is a negative pitch rate about body y
    assert (u[2] < -0.05) == leans and abs(u[1]) < 1e-6


def test_the_descent_flies_on_the_fallbacks_attitude_not_on_a_vio_that_came_back():
    """fallback_descend with the source back on the primary, whose attitude is 10 deg off
    (a VIO healthy again but wrong), and the FallbackEstimator level: the command is the one
    for a level vehicle (no rate to 'correct' the VIO's tilt), and the height loop uses the
    fallback's v_z."""
    from vioquad_drake.core.rotations import rotation_to_quat
    system = DescentOverride(0.2, (0.0, 20.0), np.full(3, 3.0))
    context = system.CreateDefaultContext()
    wrong = np.zeros(13)
    wrong[2], wrong[5] = 2.0, 0.5                       # and climbing, it says
    wrong[6:10] = rotation_to_quat(RotationMatrix(RollPitchYaw(0.17, 0.0, 0.0)).matrix())[0]
    system.GetInputPort("control").FixValue(context, [GRAVITY, 0.0, 0.0, 0.0])
    system.GetInputPort("mode").FixValue(context, [mode_code("fallback_descend")])
    system.GetInputPort("state_estimate").FixValue(context, wrong)
    system.GetInputPort("source").FixValue(context, [0])
    system.GetInputPort("fallback_attitude").FixValue(context, [1, 0, 0, 0, 0, 0, 0])
    system.GetInputPort("fallback_vertical").FixValue(context, [2.0, -0.2, 1.0])
    u = system.GetOutputPort("control").Eval(context)
    np.testing.assert_allclose(u[1:4], 0.0, atol=1e-9)
    assert u[0] == pytest.approx(GRAVITY, abs=1e-6)     # sinking at 0.2 m/s already


def fly_in_wind(wind_W, learn: bool, t_hover=6.0, t_descent=12.0, dt=0.02, mu=0.17,
                body_drag=0.05, accel_bias=(0.0, 0.0)):
    """A rigid body in a steady wind (rotor drag -mu v_air and a quadratic body drag in the
    rotor plane, both in the accelerometer), first holding its position on a perfect estimate
    (thrust leaning against the drag; `learn`: the system tracks wind and trim from it), then
    in the blind descent on the drag airspeed. Returns the ground velocity at the end."""
    from vioquad_drake.core.flatness import attitude_from_thrust
    from vioquad_drake.core.rotations import quat_to_rotation, rotation_to_quat
    from vioquad_drake.mission.descent_override import (DAMP_STATE, damp_start, damp_step,
                                                        wind_and_trim_step)
    wind = np.asarray(wind_W, float)
    x = np.zeros(13)
    x[2], x[6] = 3.0, 1.0
    damp = np.zeros(DAMP_STATE)
    f_B = np.array([0.0, 0.0, GRAVITY])
    bias = np.array([*accel_bias, 0.0])
    for k in range(int((t_hover + t_descent) / dt)):
        R = quat_to_rotation(x[6:10] / np.linalg.norm(x[6:10]))
        measured = f_B + bias
        if k * dt < t_hover:                      # the primary's position hold
            a = (-2.0 * x[3:6] - 1.0 * (x[0:3] - [0.0, 0.0, 3.0])
                 - R @ rotor_plane_drag(x, wind, mu, body_drag))
            thrust = a + [0.0, 0.0, GRAVITY]
            R_cmd = attitude_from_thrust((thrust / np.linalg.norm(thrust))[None, :],
                                         np.zeros(1))[0][0]
            x[6:10] = rotation_to_quat(R_cmd)[0]  # attitude tracked perfectly
            u = np.array([np.linalg.norm(thrust), 0.0, 0.0, 0.0])
            if learn:
                damp = wind_and_trim_step(damp, x[3:5], measured, R, mu, dt)
        else:
            v = drag_airspeed_W(measured, R, mu) + damp[4:6]
            damp = damp_start(damp, v) if damp[8] < 0.5 else damp_step(damp, v, dt)
            u = level_descent_control(x, 0.2, (0.0, 20.0), np.full(3, 3.0), damp=damp[0:4])
        f_B = rigid_body_step(x, u, rotor_plane_drag(x, wind, mu, body_drag), dt)
    return x[3:6]


@pytest.mark.parametrize("wind, bias", [([3.0, -3.5, 0.0], (0.0, 0.0)),
                                        ([-4.0, 1.0, 0.0], (0.1, -0.05))])
def test_in_wind_the_descent_holds_ground_speed_not_airspeed(wind, bias):
    """In 4-5 m/s of wind (rotor and body drag), with a constant accelerometer bias: the
    descent that learnt the wind and the trim from the primary before the switch keeps its
    ground speed near zero; without them it damps the airspeed and drifts off with the wind."""
    learnt = fly_in_wind(wind, learn=True, accel_bias=bias, t_hover=12.0)
    assert np.linalg.norm(learnt[0:2]) < 0.1
    # sinking, a little slower than 0.2 m/s: tilted into the wind, the in-plane drag has an
    # upward part that the proportional height loop leaves as a speed error
    assert -0.25 < learnt[2] < -0.05
    blind = fly_in_wind(wind, learn=False, accel_bias=bias)
    assert np.linalg.norm(blind[0:2]) > 0.5 * np.linalg.norm(wind)


@pytest.mark.parametrize("learn", [True, False])
def test_at_the_switch_the_descent_keeps_the_tilt_that_held_the_wind(learn):
    """The system itself: hovering pitched 10 deg into the wind on the primary (velocity 0,
    the accelerometer showing the drag that tilt balances), the FallbackEstimator's attitude
    the same but with another yaw (its yaw drifts): after 4 s of that, entering the descent
    commands no rotation (the trim is kept); a system that did not see the hover levels."""
    from pydrake.systems.analysis import Simulator
    from vioquad_drake.core.rotations import rotation_to_quat
    from vioquad_drake.mission.descent_override import drag_per_mass
    mu = drag_per_mass(1.5, 5.84e-6, 8.06428e-5)
    system = DescentOverride(0.2, (0.0, 20.0), np.full(3, 3.0), mu=mu)
    context = system.CreateDefaultContext()
    R_primary = RotationMatrix(RollPitchYaw(0.0, np.radians(10.0), 0.3)).matrix()
    R_fallback = RotationMatrix(RollPitchYaw(0.0, np.radians(10.0), -0.5)).matrix()
    state = np.zeros(13)
    state[2], state[6:10] = 2.0, rotation_to_quat(R_primary)[0]
    f_B = R_primary.T @ np.array([0.0, 0.0, GRAVITY])          # hovering: R f = g e_3
    system.GetInputPort("control").FixValue(context, [GRAVITY, 0.0, 0.0, 0.0])
    system.GetInputPort("state_estimate").FixValue(context, state)
    system.GetInputPort("source").FixValue(context, [0])
    system.GetInputPort("imu").FixValue(context, [*f_B, 0.0, 0.0, 0.0])
    system.GetInputPort("fallback_attitude").FixValue(
        context, [*rotation_to_quat(R_fallback)[0], 0.0, 0.0, 0.0])
    system.GetInputPort("fallback_vertical").FixValue(context, [2.0, 0.0, 1.0])
    simulator = Simulator(system, context)
    if learn:
        system.GetInputPort("mode").FixValue(context, [mode_code("search")])
        simulator.AdvanceTo(4.0)           # 8 time constants of the 0.5 s low-pass
    system.GetInputPort("mode").FixValue(context, [mode_code("fallback_descend")])
    simulator.AdvanceTo(context.get_time() + 0.01)
    u = system.GetOutputPort("control").Eval(context)
    if learn:
        # within 0.3 deg (K_ATTITUDE 6 -> 0.03 rad/s): the law takes the thrust's vertical
        # part as g, while tilted the in-plane drag carries g sin^2(10 deg) of the weight
        np.testing.assert_allclose(u[1:3], 0.0, atol=0.04)
    else:
        assert abs(u[2]) > 0.3                  # levelling: pitching back
