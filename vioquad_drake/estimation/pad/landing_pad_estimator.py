"""`LandingPadEstimator`: the landing pad from the down camera (thesis 2.4, 4.2 and (4.7)).

Inputs: `down_image` (Drake image, RGBA by default), `down_image_time` (1: its capture time,
< 0 before the first frame), `state_estimate` (13; optional: unconnected or NaN gives no world
estimate). With `measurement=True`, `down_tag_corners` (core.measurements.TagCorners, from
vehicle/measurement_sensors.py) replaces `down_image`: its tags enter after the detector. Outputs:
- `pad_estimate` (`PadEstimate`): X_WA filtered (exponential smoothing, constant-velocity Kalman
  or none), v_W, covariance 6x6 over [dtheta_W, dp_W], t_last = capture time of the newest
  detection used, visible = used in the newest processed frame, valid = ever.
- `pad_relative` (`PadRelative`): X_CA of the newest frame's fit and its capture time, from the
  image alone (the VIO-failure fallback); visible as above.
- `pad_pixel` (3): [u, v, valid] of the detected pad centre (pixels, (0, 0) = centre of the
  top-left pixel); valid 1 only for the newest processed frame, else the last pixel.
- `tag_detections` (`TagDetections`): every tag decoded in the newest processed frame, for logs
  and viewers (nothing reads it to decide).

One periodic unrestricted update every `update_period` (default 10 ms) samples the state
estimate into a short history and, when `down_image_time` has advanced, processes that frame
once (pad_tracker.py) with the body pose interpolated at the frame's capture time.
"""

from __future__ import annotations

import copy
import dataclasses
import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageRgba8U

from vioquad_drake.core.camera_model import CameraModel
from vioquad_drake.core.measurements import TagCorners
from vioquad_drake.core.port_types import STATE_SIZE, PadEstimate, PadRelative
from vioquad_drake.core.pad_layout import load_pad_layout
from vioquad_drake.estimation.pad.pad_tracker import PadTracker, StateHistory, TrackerState
from vioquad_drake.estimation.pad.tag_detection import TagDetection
from vioquad_drake.core.paths import resolve


@dataclasses.dataclass
class EstimatorState:
    tracker: TrackerState
    history: StateHistory
    last_result: object = None      # FrameResult of the newest processed frame (diagnostics)

    def __deepcopy__(self, memo):
        return EstimatorState(copy.deepcopy(self.tracker, memo), copy.deepcopy(self.history, memo),
                              self.last_result)


@dataclasses.dataclass(frozen=True)
class TagDetections:
    """The newest processed frame's decoded tags (pad or not, before the gates), its capture
    time (-1 before the first frame) and what the tracker made of it (FrameResult.status)."""
    capture_time: float = -1.0
    detections: tuple = ()          # tag_detection.TagDetection
    status: str = ""


class LandingPadEstimator(LeafSystem):
    """See the module docstring. `layout`: the PadLayout at the pad's size; `camera`: the down
    camera's CameraModel (intrinsics and mount X_BC); `config`: PadEstimatorConfig."""

    def __init__(self, layout, camera: CameraModel, config, image_model=None,
                 measurement: bool = False):
        super().__init__()
        self.tracker = PadTracker(layout, camera, config)
        self.camera, self.measurement = camera, bool(measurement)
        if self.measurement:        # tag corners instead of the image (measurement-level)
            self._image = self.DeclareAbstractInputPort(
                "down_tag_corners", AbstractValue.Make(TagCorners()))
        else:
            self._image = self.DeclareAbstractInputPort(
                "down_image", AbstractValue.Make(image_model if image_model is not None
                                                 else ImageRgba8U()))
        self._image_time = self.DeclareVectorInputPort("down_image_time", 1)
        self._state_in = self.DeclareVectorInputPort("state_estimate", STATE_SIZE)
        initial = EstimatorState(self.tracker.new_state(),
                                 StateHistory(config.history_length, config.update_period))
        self._state_index = self.DeclareAbstractState(AbstractValue.Make(initial))
        self.DeclarePeriodicUnrestrictedUpdateEvent(
            period_sec=config.update_period, offset_sec=0.0, update=self._update)
        ticket = {self.abstract_state_ticket(self._state_index)}
        self.DeclareAbstractOutputPort("pad_estimate", lambda: AbstractValue.Make(PadEstimate()),
                                       self._calc_estimate, prerequisites_of_calc=ticket)
        self.DeclareAbstractOutputPort("pad_relative", lambda: AbstractValue.Make(PadRelative()),
                                       self._calc_relative, prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("pad_pixel", 3, self._calc_pixel,
                                     prerequisites_of_calc=ticket)
        self.DeclareAbstractOutputPort("tag_detections",
                                       lambda: AbstractValue.Make(TagDetections()),
                                       self._calc_detections, prerequisites_of_calc=ticket)

    @classmethod
    def from_configs(cls, config, pad, camera: CameraModel, image_model=None,
                     measurement: bool = False):
        """`config`: PadEstimatorConfig; `pad`: PadConfig (its tag layout and size);
        `measurement`: read `down_tag_corners` instead of `down_image`."""
        layout = load_pad_layout(resolve(pad.layout), pad_size=pad.size)
        return cls(layout, camera, config, image_model, measurement)

    def estimator_state(self, context) -> EstimatorState:
        return context.get_abstract_state(self._state_index).get_value()

    def _update(self, context, state):
        # Drake hands the update a deep copy of the state: changing it in place is safe.
        s = state.get_mutable_abstract_state(self._state_index).get_value()
        t = context.get_time()
        if self._state_in.HasValue(context):
            s.history.add(t, self._state_in.Eval(context))
        capture = float(self._image_time.Eval(context)[0])
        if math.isfinite(capture) and capture >= 0.0 and capture > s.tracker.last_frame_time:
            X_WB = s.history.pose_at(capture)
            if self.measurement:
                detections = [TagDetection(i, np.asarray(c, float))
                              for i, c in self._image.Eval(context).tags]
                s.last_result = self.tracker.process(s.tracker, None, capture, X_WB, detections)
                return
            image = self._image.Eval(context)
            self._check_image(image)
            s.last_result = self.tracker.process(s.tracker, image, capture, X_WB)

    def _check_image(self, image):
        k = self.camera.intrinsics
        if image.width() != k.width or image.height() != k.height:
            raise ValueError(f"LandingPadEstimator: down_image is {image.width()}x"
                             f"{image.height()}, the down camera model is {k.width}x{k.height}")

    def _calc_estimate(self, context, output):
        e = self.estimator_state(context).tracker.estimate
        output.set_value(PadEstimate(X_WA=e.X_WA, v_W=e.v_W.copy(), covariance=e.covariance.copy(),
                                     t_last=e.t_last, visible=e.visible, valid=e.valid))

    def _calc_relative(self, context, output):
        r = self.estimator_state(context).tracker.relative
        output.set_value(PadRelative(X_CA=r.X_CA, capture_time=r.capture_time, visible=r.visible))

    def _calc_pixel(self, context, output):
        output.SetFromVector(self.estimator_state(context).tracker.pixel)

    def _calc_detections(self, context, output):
        r = self.estimator_state(context).last_result
        output.set_value(TagDetections() if r is None else TagDetections(
            r.capture_time, tuple(r.detections), r.status))
