"""DescentOverride: levels and sinks in fallback_descend, passes the controller through otherwise."""

import numpy as np
import pytest
from pydrake.math import RollPitchYaw, RotationMatrix

from vioquad_drake.core.port_types import GRAVITY, mode_code
from vioquad_drake.mission.descent_override import DescentOverride, level_descent_control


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
