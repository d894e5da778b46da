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
