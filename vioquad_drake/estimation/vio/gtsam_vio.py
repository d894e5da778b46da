"""`GtsamVio`: stereo-inertial odometry as a Drake LeafSystem (the thesis's ROVIO, replaced by
an OpenCV front end and a GTSAM fixed-lag smoother; see vio_frontend, vio_backend and
vio_estimator for the parts).

Inputs: `imu` (6: specific force a_B, omega_B), `imu_time` (1, optional: the sample's time;
unconnected means "sampled now"), `stereo_left_image`, `stereo_right_image` (ImageRgba8U),
`stereo_left_image_time`, `stereo_right_image_time` (1: capture times, -1 before the first).
With `measurement=True` the images are replaced by `stereo_features` (core.measurements.
StereoFeatures: measurement-level tracks, vehicle/measurement_sensors.py), which enter the
front end after its tracking and matching (`StereoFrontEnd.process_tracks`).
Outputs: `state_estimate` (13: [r_W, v_W, q_WB, omega_B]) updated at the IMU rate, and
`vio_status` (port_types.VioStatus), and its numbers as `vio_health` (VIO_HEALTH_COLUMNS, for
log.npz).

One periodic update at the IMU rate adds the newest IMU sample, then, when both cameras show
a new capture of the same time no later than that sample, hands that stereo frame over; the
estimator processes it then (a capture after the newest sample waits one IMU period).
The offline runner (`vioquad vio`) feeds the same sequence, so both compute the same estimate:
times are taken in whole nanoseconds and IMU values at the EuRoC export's 9 significant
digits, so that a flight recorded with `vioquad sim --record-euroc` replays bit-identically.

State: the estimator (the GTSAM smoother and the front end's tracks, which do not copy, and
copying them every IMU step would cost more than the step) lives in the Context's abstract
state behind a handle that every copy of that state shares, so Drake's own copies of the state
during an update cost nothing. The Context also counts the updates it has made (a discrete
state) and the handle counts the estimator's. When one copy of a Context (`Clone()`,
`SetTimeStateAndParametersFrom`) has moved the estimator on, the other's counts differ and its
next update raises `VioContextError` instead of feeding the same estimator twice. Initialising
a Context (`Simulator.Initialize()`: the initialisation event) gives it an estimator of its own,
restarted at the initial pose: that is how a copy gets one. The estimator's per-frame history
and timings are read from the Context (`estimator(context)`).
"""

from __future__ import annotations

import copy

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem
from pydrake.systems.sensors import ImageRgba8U

from vioquad_drake.core.errors import VioquadError
from vioquad_drake.core.measurements import StereoFeatures
from vioquad_drake.core.port_types import IMU_SIZE, STATE_SIZE, VIO_HEALTH_COLUMNS, VioStatus
from vioquad_drake.estimation.vio.stereo_rig import StereoRig
from vioquad_drake.estimation.vio.vio_estimator import VioEstimator, VioParams


class VioContextError(VioquadError, RuntimeError):
    """A GtsamVio Context whose estimator is no longer its own (see the module docstring)."""


class _EstimatorHandle:
    """The Context's estimator and the number of updates it has had. A copy of the handle is
    the handle itself (see the module docstring); the Context keeps its own count."""

    def __init__(self, estimator=None):
        self.estimator = estimator
        self.updates = 0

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


def stereo_rig_from_config(stereo_config) -> StereoRig:
    """The scenario's ideal (rectified, undistorted) pair, in the body frame (IMU = body)."""
    from vioquad_drake.core.camera_model import CameraModel
    model = CameraModel.from_camera_config(stereo_config.camera)
    k = model.intrinsics
    return StereoRig(k.width, k.height, k.fx, k.fy, k.cx, k.cy, stereo_config.baseline,
                     model.X_BC.GetAsMatrix4())


class GtsamVio(LeafSystem):
    def __init__(self, rig: StereoRig, params: VioParams = VioParams(), imu_rate_hz=200.0,
                 T_BI=np.eye(4), initial_position=(0.0, 0.0, 0.0), initial_yaw=0.0,
                 measurement: bool = False):
        super().__init__()
        self.rig, self.params, self.measurement = rig, params, bool(measurement)
        self._make = lambda: VioEstimator(rig, params, T_BI=T_BI,
                                          initial_position=initial_position,
                                          initial_yaw=initial_yaw)
        image = AbstractValue.Make(ImageRgba8U(rig.width, rig.height))
        self._imu = self.DeclareVectorInputPort("imu", IMU_SIZE)
        self._imu_time = self.DeclareVectorInputPort("imu_time", 1)
        if self.measurement:     # feature tracks instead of images (measurement-level sensors)
            self._features = self.DeclareAbstractInputPort(
                "stereo_features", AbstractValue.Make(StereoFeatures()))
        else:
            self._left = self.DeclareAbstractInputPort("stereo_left_image", image)
            self._right = self.DeclareAbstractInputPort("stereo_right_image", copy.copy(image))
        self._left_time = self.DeclareVectorInputPort("stereo_left_image_time", 1)
        self._right_time = self.DeclareVectorInputPort("stereo_right_image_time", 1)
        initial = self._make().state_estimate()
        self._xd = self.DeclareDiscreteState(BasicVector(initial))
        self._handle = self.DeclareAbstractState(AbstractValue.Make(_EstimatorHandle()))
        self._updates = self.DeclareDiscreteState(1)      # this Context's count (see above)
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
        self.DeclareVectorOutputPort(
            "vio_health", len(VIO_HEALTH_COLUMNS), self._calc_health,
            prerequisites_of_calc={self.abstract_state_ticket(self._status)})

    def _calc_health(self, context, output):
        s = context.get_abstract_state(int(self._status)).get_value()
        output.SetFromVector([s.initialised, s.healthy, s.consistency_chi2, s.bias_jumps,
                              s.bias_adapting, s.landmarks, s.tracked_features])

    @classmethod
    def from_configs(cls, vio, stereo, imu, initial_position, initial_yaw: float,
                     measurement: bool = False) -> "GtsamVio":
        """From the VioConfig, StereoConfig and ImuConfig sections and the start pose (W: origin
        on the ground below the take-off point, so the start is (x, y, rest height) with the
        scenario's yaw); `measurement`: take `stereo_features` instead of the images."""
        params = VioParams.from_configs(vio, imu)
        return cls(stereo_rig_from_config(stereo), params, imu_rate_hz=imu.rate_hz,
                   initial_position=list(initial_position), initial_yaw=initial_yaw,
                   measurement=measurement)

    def estimator(self, context) -> VioEstimator | None:
        """The estimator of this (GtsamVio's own) Context, with its per-frame history and
        timings; None before the Context is initialised. Raises VioContextError when another
        copy of the Context has moved it on."""
        handle = context.get_abstract_state(int(self._handle)).get_value()
        if handle.estimator is not None:
            self._check(context, handle)
        return handle.estimator

    def _check(self, context, handle):
        mine = int(context.get_discrete_state(self._updates).get_value()[0])
        if mine != handle.updates:
            raise VioContextError(
                f"GtsamVio '{self.get_name()}': this Context has made {mine} updates but its "
                f"estimator has had {handle.updates}: another copy of the Context (a Clone() "
                "or SetTimeStateAndParametersFrom) advanced it, or an update failed. The GTSAM "
                "estimator is not copied with a Context, so a copy cannot continue a run: "
                "initialise the copy (Simulator.Initialize()) to give it an estimator of its "
                "own, restarted at the initial pose.")

    def _initialise(self, context, state):
        est = self._make()
        est.last_frame_time = -np.inf                     # newest capture time handed over
        state.get_mutable_abstract_state(int(self._handle)).set_value(_EstimatorHandle(est))
        state.get_mutable_discrete_state(self._updates).set_value([0.0])
        state.get_mutable_discrete_state(self._xd).set_value(est.state_estimate())
        state.get_mutable_abstract_state(int(self._status)).set_value(est.status())

    def _update(self, context, state):
        handle = context.get_abstract_state(int(self._handle)).get_value()
        if handle.estimator is None:                      # a Context never initialised
            self._initialise(context, state)
            handle = state.get_abstract_state(int(self._handle)).get_value()
        else:
            self._check(context, handle)
        # Counted before the estimator changes: an update that fails half-way leaves this
        # Context behind its estimator, and it cannot be stepped again by mistake.
        handle.updates += 1
        state.get_mutable_discrete_state(self._updates).set_value([float(handle.updates)])
        est = handle.estimator
        frames_before = est.frames
        imu = self._imu.Eval(context)
        t_imu = _ns_time(self._imu_time.Eval(context)[0] if self._imu_time.HasValue(context)
                         else context.get_time())
        if t_imu >= 0:
            est.add_imu(t_imu, _export_precision(imu[0:3]), _export_precision(imu[3:6]))
        if self._left_time.HasValue(context) and self._right_time.HasValue(context):
            t_left = float(self._left_time.Eval(context)[0])
            t_right = float(self._right_time.Eval(context)[0])
            # A frame is handed over once the IMU sample at or after its capture is in (a
            # capture an ulp before this update's instant waits one IMU period): the order in
            # which the offline replay feeds a recording, so both compute the same estimate.
            t_frame = _ns_time(t_left)
            imu_covers = t_imu < 0 or t_frame <= t_imu
            if (t_left >= 0 and abs(t_left - t_right) < 1e-6 and t_left > est.last_frame_time
                    and imu_covers):
                est.last_frame_time = t_left
                if self.measurement:
                    est.add_features(t_frame, self._features.Eval(context))
                else:
                    est.add_stereo(t_frame, self._left.Eval(context).data,
                                   self._right.Eval(context).data)
        state.get_mutable_discrete_state(self._xd).set_value(est.state_estimate())
        if est.frames != frames_before or not est.initialised:
            state.get_mutable_abstract_state(int(self._status)).set_value(est.status())

    # -- run outputs (run_outputs' hook) -----------------------------------------------------

    def write_figures(self, root_context, arrays, out):
        """The estimate after each processed stereo frame, as TUM (vio_frames.tum), from the
        Context of the diagram GtsamVio is in."""
        est = self.estimator(self.GetMyContextFromRoot(root_context))
        if est is None or not est.history:
            return
        from vioquad_drake.estimation.vio.trajectory_metrics import write_tum
        t = np.array([h[0] for h in est.history])
        x = np.array([h[1] for h in est.history])
        write_tum(out / "vio_frames.tum", t, x[:, 0:3], x[:, 6:10])
