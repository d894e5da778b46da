"""StateSourceSwitch against geometry and kinematics."""

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.systems.analysis import Simulator

from vioquad_drake.core.camera_model import down_camera_mount
from vioquad_drake.core.port_types import GRAVITY, PadEstimate, PadRelative, VioStatus
from vioquad_drake.mission.state_source_switch import (StateSourceSwitch, body_from_pad_relative,
                                                       integrate_gyro)
from vioquad_drake.mission.supervisor_logic import (SOURCE_INERTIAL, SOURCE_NOT_READY,
                                                    SOURCE_PAD_RELATIVE, SOURCE_PRIMARY)

X_BC = down_camera_mount()
X_WA = RigidTransform(RollPitchYaw(0, 0, 1.2), [4.0, 4.0, 0.0])


def test_body_from_pad_relative_is_the_inverse_of_the_camera_view():
    X_WB = RigidTransform(RollPitchYaw(0.15, -0.1, 0.7), [3.6, 4.3, 1.2])
    X_CA = (X_WB @ X_BC).inverse() @ X_WA
    p = body_from_pad_relative(X_WA.translation(), X_CA.translation(),
                               X_WB.rotation().matrix(), X_BC.rotation().matrix(),
                               X_BC.translation())
    np.testing.assert_allclose(p, X_WB.translation(), atol=1e-12)


def test_gyro_integration_matches_drake():
    q0 = RotationMatrix(RollPitchYaw(0.1, 0.2, 0.3)).ToQuaternion().wxyz()
    omega = np.array([0.3, -0.2, 0.5])
    q = q0
    for _ in range(200):
        q = integrate_gyro(q, omega, 0.005)
    from pydrake.common.eigen_geometry import AngleAxis, Quaternion
    expected = RotationMatrix(Quaternion(q0)) @ RotationMatrix(
        AngleAxis(np.linalg.norm(omega) * 1.0, omega / np.linalg.norm(omega)))
    np.testing.assert_allclose(RotationMatrix(Quaternion(q)).matrix(), expected.matrix(),
                               atol=1e-9)


class Switch:
    def __init__(self):
        self.system = StateSourceSwitch(X_BC, rate_hz=200.0)
        self.simulator = Simulator(self.system)
        self.context = self.simulator.get_mutable_context()
        self.set(primary=np.full(13, np.nan), status=VioStatus(), relative=PadRelative(),
                 pad=PadEstimate(), imu=[0, 0, GRAVITY, 0, 0, 0])

    def set(self, primary=None, status=None, relative=None, pad=None, imu=None):
        s = self.system
        if primary is not None:
            s.GetInputPort("primary_state").FixValue(self.context, np.asarray(primary, float))
        if status is not None:
            s.GetInputPort("vio_status").FixValue(self.context, status)
        if relative is not None:
            s.GetInputPort("pad_relative").FixValue(self.context, relative)
        if pad is not None:
            s.GetInputPort("pad_estimate").FixValue(self.context, pad)
        if imu is not None:
            s.GetInputPort("imu").FixValue(self.context, np.asarray(imu, float))

    def advance(self, dt):
        self.simulator.AdvanceTo(self.context.get_time() + dt)

    @property
    def source(self):
        return int(self.system.GetOutputPort("source").Eval(self.context)[0])

    @property
    def state(self):
        return self.system.GetOutputPort("state_estimate").Eval(self.context)


def healthy_state(p, v):
    return np.concatenate([p, v, [1, 0, 0, 0], [0, 0, 0]])


def test_primary_passes_through_then_inertial_dead_reckoning():
    sw = Switch()
    sw.advance(0.1)
    assert sw.source == SOURCE_NOT_READY
    x = healthy_state([1.0, 2.0, 1.5], [0.5, 0.0, 0.0])
    sw.set(primary=x, status=VioStatus(initialised=True, healthy=True),
           pad=PadEstimate(X_WA=X_WA, valid=True))
    sw.advance(0.1)
    assert sw.source == SOURCE_PRIMARY
    np.testing.assert_array_equal(sw.state, x)          # unchanged, no delay
    # VIO fails, no pad: dead reckoning with a known specific force (0.2 m/s^2 extra up).
    sw.set(status=VioStatus(initialised=True, healthy=False), imu=[0, 0, GRAVITY + 0.2, 0, 0, 0])
    sw.advance(1.0)
    assert sw.source == SOURCE_INERTIAL
    s = sw.state
    np.testing.assert_allclose(s[3:6], [0.5, 0.0, 0.2 * 1.0], atol=0.01)
    np.testing.assert_allclose(s[0:3], [1.0 + 0.5, 2.0, 1.5 + 0.5 * 0.2], atol=0.02)


def test_pad_relative_pose_replaces_a_failed_vio():
    sw = Switch()
    X_WB = RigidTransform(RollPitchYaw(0, 0, 0.4), [3.8, 4.1, 1.0])
    q = X_WB.rotation().ToQuaternion().wxyz()
    x = np.concatenate([X_WB.translation(), [0, 0, 0], q, [0, 0, 0]])
    sw.set(primary=x, status=VioStatus(initialised=True, healthy=True),
           pad=PadEstimate(X_WA=X_WA, valid=True))
    sw.advance(0.1)
    # VIO now reports garbage and unhealthy; the vehicle actually sits at 0.2 m to the side.
    truth = RigidTransform(RollPitchYaw(0, 0, 0.4), [4.0, 4.1, 1.0])
    sw.set(primary=x + 5.0, status=VioStatus(initialised=True, healthy=False))
    t = sw.context.get_time()
    for k in range(30):   # one second of pad-relative frames at 30 Hz
        X_CA = (truth @ X_BC).inverse() @ X_WA
        sw.set(relative=PadRelative(X_CA=X_CA, capture_time=t + k / 30.0, visible=True))
        sw.advance(1.0 / 30.0)
    assert sw.source == SOURCE_PAD_RELATIVE
    np.testing.assert_allclose(sw.state[0:3], truth.translation(), atol=0.01)
    # Frames stop: after 0.3 s it is dead reckoning.
    sw.advance(0.5)
    assert sw.source == SOURCE_INERTIAL
