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

Output `source`: 0 primary, 1 pad-relative, 2 inertial, 3 primary not ready yet.
"""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

from vioquad_drake.core.port_types import GRAVITY_W, IMU_SIZE, STATE_SIZE, PadEstimate, PadRelative
from vioquad_drake.core.rotations import quat_multiply, quat_to_rotation
from vioquad_drake.mission.supervisor_logic import (SOURCE_INERTIAL, SOURCE_NOT_READY,
                                                    SOURCE_PAD_RELATIVE, SOURCE_PRIMARY)

PAD_RELATIVE_FRESH_S = 0.3
ALPHA, BETA = 0.5, 0.2   # alpha-beta gains per pad-relative frame


def integrate_gyro(q, omega_B, dt: float) -> np.ndarray:
    """q_WB advanced by a constant body rate over dt (exact for constant omega)."""
    angle = float(np.linalg.norm(omega_B)) * dt
    if angle < 1e-12:
        return q
    axis = np.asarray(omega_B) / np.linalg.norm(omega_B)
    dq = np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * axis])
    q = quat_multiply(q, dq)
    return q / np.linalg.norm(q)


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
    `imu` (6). Outputs `state_estimate` (13) and `source` (1)."""

    def __init__(self, camera_X_BC, rate_hz: float = 200.0, with_vio_status: bool = True):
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
        # [p (3), v (3), q (4), omega (3), source, last pad-relative time, p_WA (3), pad valid]
        initial = np.zeros(19)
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
        elif int(s[13]) == SOURCE_NOT_READY:
            pass   # never flown yet: nothing to fall back from
        else:
            self._dead_reckon(s, imu)
            relative = self._relative_in.Eval(context)
            if (s[18] > 0.5 and relative.visible and relative.capture_time > s[14]
                    and np.all(np.isfinite(relative.X_CA.translation()))):
                self._correct(s, relative)
            fresh = context.get_time() - s[14] < PAD_RELATIVE_FRESH_S
            s[13] = SOURCE_PAD_RELATIVE if fresh else SOURCE_INERTIAL
        discrete_state.get_mutable_vector(self._state).SetFromVector(s)

    def _dead_reckon(self, s, imu):
        q = s[6:10]
        omega, specific_force = imu[3:6], imu[0:3]
        R = quat_to_rotation(q)
        a_W = R @ specific_force + GRAVITY_W
        s[0:3] += s[3:6] * self._dt + 0.5 * a_W * self._dt ** 2
        s[3:6] += a_W * self._dt
        s[6:10] = integrate_gyro(q, omega, self._dt)
        s[10:13] = omega

    def _correct(self, s, relative):
        R_WB = quat_to_rotation(s[6:10])
        measured = body_from_pad_relative(s[15:18], relative.X_CA.translation(), R_WB,
                                          self._R_BC, self._p_BC)
        interval = min(max(relative.capture_time - s[14], 1.0 / 30.0), 0.5) \
            if np.isfinite(s[14]) else 1.0 / 30.0
        residual = measured - s[0:3]
        s[0:3] += ALPHA * residual
        s[3:6] += BETA / interval * residual
        s[14] = relative.capture_time
