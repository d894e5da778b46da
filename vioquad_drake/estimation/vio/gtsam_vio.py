"""`GtsamVio`: stereo-inertial odometry as a Drake LeafSystem (the thesis's ROVIO, replaced by
an OpenCV front end and a GTSAM fixed-lag smoother; see vio_frontend, vio_backend and
vio_estimator for the parts).

Inputs: `imu` (6: specific force a_B, omega_B), `imu_time` (1, optional: the sample's time;
unconnected means "sampled now"), `stereo_left_image`, `stereo_right_image` (ImageRgba8U),
`stereo_left_image_time`, `stereo_right_image_time` (1: capture times, -1 before the first).
Outputs: `state_estimate` (13: [r_W, v_W, q_WB, omega_B]) updated at the IMU rate, and
`vio_status` (interfaces.VioStatus).

One periodic update at the IMU rate adds the newest IMU sample, then, when both cameras show
a new capture of the same time, hands that stereo frame over; the estimator processes it as
soon as the IMU sample at or after its capture time is in (at most one IMU period later).
The offline runner (`vioquad vio`) feeds the same sequence, so both compute the same estimate:
times are taken in whole nanoseconds and IMU values at the EuRoC export's 9 significant
digits, so that a flight recorded with `vioquad sim --record-euroc` replays bit-identically.

The estimator object lives in the Context's abstract state behind a handle that Drake's state
copies share (copying a GTSAM smoother per update would be wasteful); an initialisation event
makes a fresh one, so `Simulator.Initialize()` restarts the estimator.
"""

from __future__ import annotations

import copy

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem
from pydrake.systems.sensors import ImageRgba8U

from vioquad_drake.core.port_types import IMU_SIZE, STATE_SIZE, VioStatus
from vioquad_drake.estimation.vio.vio_estimator import VioEstimator, VioParams
from vioquad_drake.estimation.vio.stereo_front_end import StereoRig


class _Shared:
    """An abstract-state value whose copies are the same object (see the module docstring)."""

    def __init__(self, value=None):
        self.value = value

    def __deepcopy__(self, memo):
        return self

    def __copy__(self):
        return self


def _ns_time(t: float) -> float:
    """Times in whole nanoseconds, as EuRoC stamps them."""
    return round(float(t) * 1e9) * 1e-9


def _export_precision(values) -> np.ndarray:
    """IMU values at the 9 significant digits `vioquad sim --record-euroc` writes (far below
    the sensor noise): with times in ns, an exported flight replays bit-identically offline."""
    return np.array([float(f"{v:.9g}") for v in values])


def stereo_rig_from_scenario(stereo_config) -> StereoRig:
    """The scenario's ideal (rectified, undistorted) pair, in the body frame (IMU = body)."""
    from vioquad_drake.core.camera_model import CameraModel
    model = CameraModel.from_camera_config(stereo_config.camera)
    k = model.intrinsics
    return StereoRig(k.width, k.height, k.fx, k.fy, k.cx, k.cy, stereo_config.baseline,
                     model.X_BC.GetAsMatrix4())


class GtsamVio(LeafSystem):
    def __init__(self, rig: StereoRig, params: VioParams = VioParams(), imu_rate_hz=200.0,
                 T_BI=np.eye(4), initial_position=(0.0, 0.0, 0.0), initial_yaw=0.0):
        super().__init__()
        self.rig, self.params = rig, params
        self._make = lambda: VioEstimator(rig, params, T_BI=T_BI,
                                          initial_position=initial_position,
                                          initial_yaw=initial_yaw)
        image = AbstractValue.Make(ImageRgba8U(rig.width, rig.height))
        self._imu = self.DeclareVectorInputPort("imu", IMU_SIZE)
        self._imu_time = self.DeclareVectorInputPort("imu_time", 1)
        self._left = self.DeclareAbstractInputPort("stereo_left_image", image)
        self._right = self.DeclareAbstractInputPort("stereo_right_image", copy.copy(image))
        self._left_time = self.DeclareVectorInputPort("stereo_left_image_time", 1)
        self._right_time = self.DeclareVectorInputPort("stereo_right_image_time", 1)
        initial = self._make().state_estimate()
        self._xd = self.DeclareDiscreteState(BasicVector(initial))
        self._handle = self.DeclareAbstractState(AbstractValue.Make(_Shared()))
        self._status = self.DeclareAbstractState(AbstractValue.Make(VioStatus()))
        self.DeclareInitializationUnrestrictedUpdateEvent(self._initialise)
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_sec=1.0 / imu_rate_hz, offset_sec=0.0,
                                                    update=self._update)
        self.DeclareVectorOutputPort(
            "state_estimate", STATE_SIZE,
            lambda c, out: out.SetFromVector(c.get_discrete_state(self._xd).get_value()),
            prerequisites_of_calc={self.xd_ticket()})
        self.DeclareAbstractOutputPort(
            "vio_status", lambda: AbstractValue.Make(VioStatus()),
            lambda c, out: out.set_value(c.get_abstract_state(int(self._status)).get_value()),
            prerequisites_of_calc={self.abstract_state_ticket(self._status)})
        self._last_estimator = None

    @classmethod
    def from_scenario(cls, scenario, rest_height: float) -> "GtsamVio":
        """Stereo pair, IMU noise and rate, and the start pose (W: origin on the ground below
        the take-off point, so the start is (x, y, rest height) with the scenario's yaw)."""
        vc = scenario.vehicle
        z = vc.initial_position[2] if len(vc.initial_position) == 3 else rest_height
        position = [vc.initial_position[0], vc.initial_position[1], z]
        params = VioParams.from_scenario(scenario.estimator.vio, scenario.sensors.imu)
        return cls(stereo_rig_from_scenario(scenario.sensors.stereo), params,
                   imu_rate_hz=scenario.sensors.imu.rate_hz, initial_position=position,
                   initial_yaw=vc.initial_yaw)

    def estimator(self, context) -> VioEstimator:
        return context.get_abstract_state(int(self._handle)).get_value().value

    @property
    def last_estimator(self):
        """The estimator of the newest run (its timings and per-frame history)."""
        return self._last_estimator

    def _initialise(self, context, state):
        est = self._make()
        est.last_frame_time = -np.inf                     # newest capture time handed over
        state.get_mutable_abstract_state(int(self._handle)).set_value(_Shared(est))
        state.get_mutable_discrete_state(self._xd).set_value(est.state_estimate())
        state.get_mutable_abstract_state(int(self._status)).set_value(est.status())
        self._last_estimator = est

    def _update(self, context, state):
        est = context.get_abstract_state(int(self._handle)).get_value().value
        if est is None:                                   # a Context never initialised
            self._initialise(context, state)
            est = state.get_abstract_state(int(self._handle)).get_value().value
        frames_before = est.frames
        imu = self._imu.Eval(context)
        t_imu = (self._imu_time.Eval(context)[0] if self._imu_time.HasValue(context)
                 else context.get_time())
        if t_imu >= 0:
            est.add_imu(_ns_time(t_imu), _export_precision(imu[0:3]),
                        _export_precision(imu[3:6]))
        if self._left_time.HasValue(context) and self._right_time.HasValue(context):
            t_left = float(self._left_time.Eval(context)[0])
            t_right = float(self._right_time.Eval(context)[0])
            if t_left >= 0 and abs(t_left - t_right) < 1e-6 and t_left > est.last_frame_time:
                est.last_frame_time = t_left
                est.add_stereo(_ns_time(t_left), self._left.Eval(context).data,
                               self._right.Eval(context).data)
        state.get_mutable_discrete_state(self._xd).set_value(est.state_estimate())
        if est.frames != frames_before or not est.initialised:
            state.get_mutable_abstract_state(int(self._status)).set_value(est.status())

    # -- run outputs (diagram_builder's hooks) ---------------------------------------------

    def summary_fields(self) -> dict:
        est = self._last_estimator
        if est is None:
            return {}
        return {"vio_frontend_ms": list(est.frontend_ms), "vio_backend_ms": list(est.backend_ms)}

    def write_figures(self, arrays, out):
        """The estimate after each processed stereo frame, as TUM (vio_frames.tum)."""
        est = self._last_estimator
        if est is None or not est.history:
            return
        from vioquad_drake.estimation.vio.trajectory_metrics import write_tum
        t = np.array([h[0] for h in est.history])
        x = np.array([h[1] for h in est.history])
        write_tum(out / "vio_frames.tum", t, x[:, 0:3], x[:, 6:10])
