"""StateSourceSwitch against geometry and kinematics."""

import numpy as np
import pytest
from pydrake.common.eigen_geometry import Quaternion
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
    def __init__(self, with_fallback=False):
        self.system = StateSourceSwitch(X_BC, rate_hz=200.0, with_fallback=with_fallback)
        self.simulator = Simulator(self.system)
        self.context = self.simulator.get_mutable_context()
        self.set(primary=np.full(13, np.nan), status=VioStatus(), relative=PadRelative(),
                 pad=PadEstimate(), imu=[0, 0, GRAVITY, 0, 0, 0])
        if with_fallback:   # not initialised yet: q = 0, vertical invalid
            self.set(attitude=np.zeros(7), vertical=[0.0, 0.0, 0.0])

    def set(self, primary=None, status=None, relative=None, pad=None, imu=None, attitude=None,
            vertical=None):
        s = self.system
        if attitude is not None:
            s.GetInputPort("fallback_attitude").FixValue(self.context, np.asarray(attitude, float))
        if vertical is not None:
            s.GetInputPort("fallback_vertical").FixValue(self.context, np.asarray(vertical, float))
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


def test_without_fallback_inputs_the_ports_are_as_before():
    system = StateSourceSwitch(X_BC, rate_hz=200.0)
    assert not system.HasInputPort("fallback_attitude")
    assert not system.HasInputPort("fallback_vertical")
    assert StateSourceSwitch(X_BC, with_fallback=True).HasInputPort("fallback_vertical")


def test_fallback_takes_attitude_and_vertical_from_the_fallback_estimator():
    sw = Switch(with_fallback=True)
    x = np.concatenate([[1.0, 2.0, 2.5], [0.3, 0.0, 0.0],
                        RotationMatrix(RollPitchYaw(0, 0, 0.4)).ToQuaternion().wxyz(), [0, 0, 0]])
    # The fallback's Mahony attitude: a 0.05 rad roll the VIO missed, its yaw drifted to 0.1.
    q_fb = RotationMatrix(RollPitchYaw(0.05, 0.0, 0.1)).ToQuaternion().wxyz()
    omega_fb = [0.01, -0.02, 0.0]
    sw.set(primary=x, status=VioStatus(initialised=True, healthy=True),
           attitude=np.concatenate([q_fb, omega_fb]), vertical=[2.45, -0.05, 1.0])
    sw.advance(0.1)
    assert sw.source == SOURCE_PRIMARY
    np.testing.assert_array_equal(sw.state, x)         # the primary, untouched, while ok
    # VIO fails; the IMU's specific force says +0.3 m/s^2 up (IMU-only z would climb), the
    # baro/rangefinder filter says 2.4 m descending at 0.2 m/s.
    sw.set(status=VioStatus(initialised=True, healthy=False), vertical=[2.4, -0.2, 1.0],
           imu=[0, 0, GRAVITY + 0.3, 0.5, 0.5, 0.5])
    sw.advance(1.0)
    assert sw.source == SOURCE_INERTIAL
    s = sw.state
    assert s[2] == pytest.approx(2.4) and s[5] == pytest.approx(-0.2)
    np.testing.assert_allclose(s[10:13], omega_fb)      # bias-corrected, not the raw 0.5s
    rpy = RollPitchYaw(RotationMatrix(Quaternion(s[6:10] / np.linalg.norm(s[6:10]))))
    assert rpy.roll_angle() == pytest.approx(0.05, abs=1e-9)
    assert rpy.yaw_angle() == pytest.approx(0.4, abs=1e-9)   # turned onto the VIO's last yaw
    # Horizontal: dead reckoning with that attitude (the roll tilts the thrust toward -y).
    R = RotationMatrix(RollPitchYaw(0.05, 0.0, 0.4)).matrix()
    a = R @ [0, 0, GRAVITY + 0.3]
    np.testing.assert_allclose(s[3:5], np.array([0.3, 0.0]) + a[0:2] * 1.0, atol=0.01)
    np.testing.assert_allclose(s[0:2], np.array([1.0 + 0.3, 2.0]) + 0.5 * a[0:2], atol=0.02)
    # The vertical filter loses its sensors: z and v_z go on by the IMU from where they were.
    sw.set(vertical=[9.0, 9.0, 0.0], imu=[0, 0, GRAVITY + 0.3, 0, 0, 0])
    sw.advance(1.0)
    s = sw.state
    assert s[5] == pytest.approx(-0.2 + a[2] - GRAVITY, abs=0.01)
    assert s[2] < 2.4 + 0.2


def test_pad_relative_uses_the_fallback_attitude_and_keeps_its_height():
    sw = Switch(with_fallback=True)
    X_WB = RigidTransform(RollPitchYaw(0, 0, 0.4), [3.8, 4.1, 1.0])
    x = np.concatenate([X_WB.translation(), [0, 0, 0], X_WB.rotation().ToQuaternion().wxyz(),
                        [0, 0, 0]])
    # The VIO's attitude was level; the truth (and the Mahony filter) has a 0.1 rad pitch.
    truth = RigidTransform(RollPitchYaw(0, 0.1, 0.4), [4.0, 4.1, 0.98])
    q_fb = RotationMatrix(RollPitchYaw(0, 0.1, -0.3)).ToQuaternion().wxyz()   # yaw drifted
    sw.set(primary=x, status=VioStatus(initialised=True, healthy=True),
           pad=PadEstimate(X_WA=X_WA, valid=True), attitude=np.concatenate([q_fb, [0, 0, 0]]),
           vertical=[0.98, 0.0, 1.0])
    sw.advance(0.1)
    a = truth.rotation().matrix().T @ [0, 0, GRAVITY]     # hovering: f = R^T g
    sw.set(primary=x + 5.0, status=VioStatus(initialised=True, healthy=False),
           imu=np.concatenate([a, [0, 0, 0]]))
    t = sw.context.get_time()
    for k in range(30):
        X_CA = (truth @ X_BC).inverse() @ X_WA
        sw.set(relative=PadRelative(X_CA=X_CA, capture_time=t + k / 30.0, visible=True))
        sw.advance(1.0 / 30.0)
    assert sw.source == SOURCE_PAD_RELATIVE
    np.testing.assert_allclose(sw.state[0:2], truth.translation()[0:2], atol=0.01)
    assert sw.state[2] == pytest.approx(0.98)           # z from the vertical filter only
