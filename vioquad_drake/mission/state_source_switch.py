"""`StateSourceSwitch`: which state estimate the mission and the controller fly on.

- `primary` (VIO, or ground truth / the autopilot's estimate): while it is initialised, healthy
  and finite, it is passed through unchanged.
- VIO unhealthy with the pad in view: the pad-relative pose. The body position comes from the
  pad's position in the camera frame (`pad_relative`, independent of VIO) and the last good pad
  estimate in W, p_WB = p_WA - R_WC p_CA - R_WB p_BC, with R_WB from the gyro integrated from
  the last good attitude (a multirotor's accelerometer sees thrust, not gravity, so it cannot
  correct tilt); velocity and position between frames from the IMU, corrected per frame by a
  fixed-gain (alpha-beta) filter.
- Neither: dead reckoning on the IMU, reported as `inertial` so that the mission levels and
  descends instead of holding a position it no longer knows.

With a `FallbackEstimator` (constructor `with_fallback`, inputs `fallback_attitude` (7) and
`fallback_vertical` (3)) the fallback leans on nothing of the failed VIO but the last good
horizontal position and velocity: attitude and body rate come from its Mahony filter on the raw
IMU (its own gyro bias: the VIO's may be the fault), z and v_z from its baro/rangefinder Kalman
filter while that is valid; the horizontal dead reckoning and the pad-relative pose use the
Mahony attitude, and the pad-relative correction then acts on x, y only (one vertical source, so
that the vertical speed the descent regulates does not jump per camera frame). Until the
fallback is initialised (q = 0) or while its vertical is invalid, the gyro integration and the
IMU's vertical dead reckoning of before are used. The Mahony yaw (nothing measures it) is
turned onto the last good primary's: the offset between the two is kept while the primary is ok,
so that the attitude does not jump in yaw at the switch and the pad-relative pose, which rotates
the camera's view by it, stays in the frame of the pad estimate.

Output `source`: 0 primary, 1 pad-relative, 2 inertial, 3 primary not ready yet.
"""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

from vioquad_drake.core.port_types import GRAVITY_W, IMU_SIZE, STATE_SIZE, PadEstimate, PadRelative
from vioquad_drake.core.rotations import quat_multiply, quat_to_rotation, quat_to_yaw, yaw_to_quat
from vioquad_drake.estimation.fallback.fallback_estimator import usable_attitude, usable_vertical
from vioquad_drake.estimation.fallback.mahony import integrate_gyro
from vioquad_drake.mission.supervisor_logic import (SOURCE_INERTIAL, SOURCE_NOT_READY,
                                                    SOURCE_PAD_RELATIVE, SOURCE_PRIMARY)

PAD_RELATIVE_FRESH_S = 0.3
ALPHA, BETA = 0.5, 0.2   # alpha-beta gains per pad-relative frame


def body_from_pad_relative(p_WA, p_CA, R_WB, R_BC, p_BC) -> np.ndarray:
    """p_WB from the pad origin seen in the camera and the body attitude."""
    R_WC = R_WB @ R_BC
    return np.asarray(p_WA) - R_WC @ np.asarray(p_CA) - R_WB @ np.asarray(p_BC)


def primary_ok(x, vio_status) -> bool:
    if not np.all(np.isfinite(x)) or np.linalg.norm(x[6:10]) < 0.5:
        return False
    return vio_status is None or bool(vio_status.initialised and vio_status.healthy)


class StateSourceSwitch(LeafSystem):
    """Inputs `primary_state` (13), `vio_status` (optional), `pad_relative`, `pad_estimate`,
    `imu` (6), `fallback_attitude` (7) and `fallback_vertical` (3) (both with `with_fallback`).
    Outputs `state_estimate` (13) and `source` (1)."""

    def __init__(self, camera_X_BC, rate_hz: float = 200.0, with_vio_status: bool = True,
                 with_fallback: bool = False):
        super().__init__()
        from vioquad_drake.core.port_types import VioStatus
        self._R_BC = camera_X_BC.rotation().matrix()
        self._p_BC = camera_X_BC.translation()
        self._dt = 1.0 / rate_hz
        self._primary_in = self.DeclareVectorInputPort("primary_state", STATE_SIZE)
        self._status_in = (self.DeclareAbstractInputPort("vio_status",
                                                         AbstractValue.Make(VioStatus()))
                           if with_vio_status else None)
        self._relative_in = self.DeclareAbstractInputPort("pad_relative",
                                                          AbstractValue.Make(PadRelative()))
        self._pad_in = self.DeclareAbstractInputPort("pad_estimate", AbstractValue.Make(PadEstimate()))
        self._imu_in = self.DeclareVectorInputPort("imu", IMU_SIZE)
        self._attitude_in = (self.DeclareVectorInputPort("fallback_attitude", 7)
                             if with_fallback else None)
        self._vertical_in = (self.DeclareVectorInputPort("fallback_vertical", 3)
                             if with_fallback else None)
        # [p (3), v (3), q (4), omega (3), source, last pad-relative time, p_WA (3), pad valid,
        #  yaw of the primary minus the fallback's]
        initial = np.zeros(20)
        initial[6] = 1.0
        initial[13] = SOURCE_NOT_READY
        initial[14] = -np.inf
        self._state = self.DeclareDiscreteState(BasicVector(initial))
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=self._dt, offset_sec=0.0,
                                                update=self._update)
        self.DeclareVectorOutputPort("state_estimate", STATE_SIZE, self._calc_state)
        self.DeclareVectorOutputPort(
            "source", 1, lambda c, out: out.SetFromVector(
                [c.get_discrete_state(self._state).get_value()[13]]),
            prerequisites_of_calc={self.xd_ticket()})

    def _vio_status(self, context):
        return self._status_in.Eval(context) if self._status_in is not None else None

    def _calc_state(self, context, output):
        s = context.get_discrete_state(self._state).get_value()
        if int(s[13]) in (SOURCE_PRIMARY, SOURCE_NOT_READY):
            # Pass the primary through without a sample delay while it is in charge.
            output.SetFromVector(self._primary_in.Eval(context))
        else:
            output.SetFromVector(s[0:13])

    def _update(self, context, discrete_state):
        s = context.get_discrete_state(self._state).get_value().copy()
        x = self._primary_in.Eval(context)
        status = self._vio_status(context)
        pad = self._pad_in.Eval(context)
        imu = self._imu_in.Eval(context)
        if primary_ok(x, status):
            s[0:13] = x
            s[13] = SOURCE_PRIMARY
            if pad.valid:
                s[15:18], s[18] = pad.X_WA.translation(), 1.0
            attitude, _ = self._fallback(context)
            if attitude is not None:
                s[19] = quat_to_yaw(x[6:10] / np.linalg.norm(x[6:10])) - quat_to_yaw(attitude[0:4])
        elif int(s[13]) == SOURCE_NOT_READY:
            pass   # never flown yet: nothing to fall back from
        else:
            attitude, vertical = self._fallback(context)
            self._dead_reckon(s, imu, attitude, vertical)
            relative = self._relative_in.Eval(context)
            if (s[18] > 0.5 and relative.visible and relative.capture_time > s[14]
                    and np.all(np.isfinite(relative.X_CA.translation()))):
                self._correct(s, relative, horizontal_only=vertical is not None)
            fresh = context.get_time() - s[14] < PAD_RELATIVE_FRESH_S
            s[13] = SOURCE_PAD_RELATIVE if fresh else SOURCE_INERTIAL
        discrete_state.get_mutable_vector(self._state).SetFromVector(s)

    def _fallback(self, context):
        """(attitude (7) or None, vertical [z, v_z] or None): the FallbackEstimator's where it
        has them (initialised, finite, valid)."""
        if self._attitude_in is None:
            return None, None
        return (usable_attitude(self._attitude_in.Eval(context)),
                usable_vertical(self._vertical_in.Eval(context)))

    def _dead_reckon(self, s, imu, attitude=None, vertical=None):
        specific_force = imu[0:3]
        if attitude is not None:
            q = quat_multiply(yaw_to_quat(s[19]), attitude[0:4])   # onto the primary's yaw
            s[6:10] = q / np.linalg.norm(q)
            s[10:13] = attitude[4:7]
        R = quat_to_rotation(s[6:10])
        a_W = R @ specific_force + GRAVITY_W
        s[0:3] += s[3:6] * self._dt + 0.5 * a_W * self._dt ** 2
        s[3:6] += a_W * self._dt
        if attitude is None:
            omega = imu[3:6]
            s[6:10] = integrate_gyro(s[6:10], omega, self._dt)
            s[10:13] = omega
        if vertical is not None:
            s[2], s[5] = vertical

    def _correct(self, s, relative, horizontal_only: bool = False):
        R_WB = quat_to_rotation(s[6:10])
        measured = body_from_pad_relative(s[15:18], relative.X_CA.translation(), R_WB,
                                          self._R_BC, self._p_BC)
        interval = min(max(relative.capture_time - s[14], 1.0 / 30.0), 0.5) \
            if np.isfinite(s[14]) else 1.0 / 30.0
        residual = measured - s[0:3]
        if horizontal_only:
            residual[2] = 0.0       # z has its own (baro/rangefinder) source
        s[0:3] += ALPHA * residual
        s[3:6] += BETA / interval * residual
        s[14] = relative.capture_time
