"""The pad estimator's per-frame work as pure code (no Context): detect, gate, fit, carry to W by
(4.7) with the body pose at the capture time, filter. `LandingPadEstimator`
(landing_pad_estimator.py) holds a `PadTracker` and keeps its `TrackerState` and a `StateHistory` in its Drake state.

(4.7) is printed as T_A^W = T_A^C T_C^B T_B^W; composed in the order that works,
X_WA = X_WB X_BC X_CA.

Gates, in order (simulated faults such as tag occlusions act on the images, in the sensor path,
never here): tag ids not on the pad (and a pad id seen twice) are dropped; the joint fit drops tags whose corners miss it by
more than `max_reprojection_px`; the world estimate takes the planar (IPPE) solution whose pad
normal is within `max_normal_angle` of world up, or none. `pad_relative` is the best image fit
without the normal gate, so it never depends on the state estimate.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import time

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

from vioquad_drake.core.port_types import PadEstimate, PadRelative
from vioquad_drake.core.rotations import rotation_matrix, unit_quaternion
from vioquad_drake.estimation.pad.pad_filter import make_filter
from vioquad_drake.estimation.pad.pad_pose import (covariance_in_world, normal_angle_from_vertical,
                                                   pad_centre_pixel, solve_pad_pose)
from vioquad_drake.estimation.pad.tag_detection import (decimation_for_distance, gate_border,
                                                        gate_ids, make_backend, to_gray)

RECENT_FIT_S = 0.5      # a fit this recent sets the decimation by its range


class StateHistory:
    """The last `length` seconds of 13-state estimates; `pose_at(t)` interpolates X_WB
    (position linearly, attitude by slerp). Non-finite samples are skipped."""

    def __init__(self, length: float = 0.5, period: float = 0.01):
        self.size = max(4, int(math.ceil(length / period)) + 2)
        self.times = np.full(self.size, -np.inf)
        self.states = np.zeros((self.size, 13))
        self.count = 0

    def __deepcopy__(self, memo):
        twin = copy.copy(self)
        twin.times, twin.states = self.times.copy(), self.states.copy()
        return twin

    def add(self, t: float, x) -> bool:
        x = np.asarray(x, dtype=float)
        if x.shape != (13,) or not np.all(np.isfinite(x)) or np.linalg.norm(x[6:10]) < 0.5:
            return False
        if self.count and t <= self.times[(self.count - 1) % self.size]:
            if t == self.times[(self.count - 1) % self.size]:
                self.states[(self.count - 1) % self.size] = x
            return True
        i = self.count % self.size
        self.times[i], self.states[i] = float(t), x
        self.count += 1
        return True

    def _ordered(self):
        n = min(self.count, self.size)
        idx = [(self.count - n + k) % self.size for k in range(n)]
        return self.times[idx], self.states[idx]

    def pose_at(self, t: float, slack: float = 1e-6) -> RigidTransform | None:
        """X_WB at t, or None when t is outside the kept samples."""
        times, states = self._ordered()
        if len(times) == 0 or t < times[0] - slack or t > times[-1] + slack:
            return None
        k = int(np.searchsorted(times, t))
        if k == 0 or len(times) == 1:
            return _pose(states[0])
        if k >= len(times):
            return _pose(states[-1])
        t0, t1 = times[k - 1], times[k]
        s = 0.0 if t1 <= t0 else (t - t0) / (t1 - t0)
        p = (1.0 - s) * states[k - 1, 0:3] + s * states[k, 0:3]
        q0, q1 = unit_quaternion(states[k - 1, 6:10]), unit_quaternion(states[k, 6:10])
        return RigidTransform(RotationMatrix(q0.slerp(s, q1)), p)


def _pose(x) -> RigidTransform:
    return RigidTransform(rotation_matrix(x[6:10]), x[0:3])


@dataclasses.dataclass
class TrackerState:
    """Everything that changes from frame to frame (deep-copyable Drake state)."""
    filter: object
    estimate: PadEstimate = dataclasses.field(default_factory=PadEstimate)
    relative: PadRelative = dataclasses.field(default_factory=PadRelative)
    pixel: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))
    last_frame_time: float = -math.inf     # capture time of the newest processed frame
    last_range: float = math.nan           # camera to pad centre in the newest fit, m
    last_fit_time: float = -math.inf
    misses: int = 0                        # processed frames since the last fit
    frames: int = 0
    fits: int = 0

    def __deepcopy__(self, memo):
        return dataclasses.replace(
            self, filter=copy.deepcopy(self.filter, memo),
            estimate=dataclasses.replace(self.estimate, v_W=self.estimate.v_W.copy(),
                                         covariance=self.estimate.covariance.copy()),
            relative=dataclasses.replace(self.relative), pixel=self.pixel.copy())


@dataclasses.dataclass
class FrameResult:
    capture_time: float
    decimate: float
    status: str     # fit | no_tags | no_fit | no_state | normal | stale
    detections: list = dataclasses.field(default_factory=list)   # every decoded tag
    foreign_ids: list = dataclasses.field(default_factory=list)
    fit: object = None          # PadPoseFit of the image alone
    X_WA: RigidTransform | None = None     # the world measurement fed to the filter
    normal_angle: float = math.nan
    detect_ms: float = 0.0
    total_ms: float = 0.0


class PadTracker:
    def __init__(self, layout, camera, config):
        self.layout, self.camera, self.config = layout, camera, config
        self.backend = make_backend(config.backend, config.threads)
        self.K = camera.intrinsics.K
        self.largest_tag = max(t.size for t in layout.tags)

    def new_state(self) -> TrackerState:
        cx, cy = self.camera.intrinsics.cx, self.camera.intrinsics.cy
        return TrackerState(filter=make_filter(self.config), pixel=np.array([cx, cy, 0.0]))

    def decimation(self, state: TrackerState, capture_time: float, X_WB):
        """(quad decimation, tracking) by the estimated distance: the newest fit's range
        (tracking), else the camera's height above the pad (or the ground) from the state
        estimate. Searching, every other missed frame uses `search_decimate`, so a too-coarse
        guess cannot hide the pad."""
        c = self.config
        distance, tracking = None, False
        if capture_time - state.last_fit_time <= RECENT_FIT_S and math.isfinite(state.last_range):
            distance, tracking = state.last_range, True
        elif X_WB is not None:
            X_WC = self.camera.X_WC(X_WB)
            pad_z = state.estimate.X_WA.translation()[2] if state.estimate.valid else 0.0
            down = -X_WC.rotation().matrix()[2, 2]
            height = X_WC.translation()[2] - pad_z
            if height > 0.0:
                distance = height / max(down, 0.5)
        d = decimation_for_distance(distance, self.camera.intrinsics.fx, self.largest_tag,
                                    c.min_decimated_tag_px, c.search_decimate)
        if not tracking and state.misses % 2 == 1:
            d = min(d, c.search_decimate)
        return d, tracking

    def _marginal(self, distance: float, decimate: float) -> bool:
        """The largest tag within twice its minimum width at this decimation (a coarser grid
        than the search's): worth a second look when it found fewer than two tags."""
        if decimate <= self.config.search_decimate:
            return False
        edge_px = self.camera.intrinsics.fx * self.largest_tag / distance
        return edge_px / decimate < 2.0 * self.config.min_decimated_tag_px

    def _pad_tags(self, detections):
        kept, foreign = gate_ids(detections, self.layout)
        k = self.camera.intrinsics
        return gate_border(kept, k.width, k.height), foreign

    def process(self, state: TrackerState, image, capture_time: float,
                X_WB: RigidTransform | None, detections=None) -> FrameResult:
        """One new frame captured at `capture_time`; X_WB: the body pose then (None: unknown).
        Updates `state` (outputs included) and returns what happened. While tracking, a frame
        with fewer than two pad tags at a marginal decimation is detected again at
        `search_decimate` (a single distant tag gives a weak pose). Measurement-level input:
        `image` None and the frame's `detections` (TagDetections) given: the detector is
        skipped, the gates and everything after are the same."""
        start = time.perf_counter()
        c = self.config
        state.frames += 1
        state.last_frame_time = float(capture_time)
        state.estimate.visible = False
        state.relative.visible = False
        state.pixel[2] = 0.0
        decimate, tracking = self.decimation(state, capture_time, X_WB)
        result = FrameResult(capture_time=float(capture_time), decimate=decimate, status="")
        t0 = time.perf_counter()
        if image is None:
            result.detections = list(detections)
            kept, result.foreign_ids = self._pad_tags(result.detections)
        else:
            gray = to_gray(image)
            result.detections = self.backend.detect(gray, decimate)
            kept, result.foreign_ids = self._pad_tags(result.detections)
        if (image is not None and tracking and len(kept) < 2
                and self._marginal(state.last_range, decimate)):
            result.decimate = c.search_decimate
            result.detections = self.backend.detect(gray, c.search_decimate)
            kept, result.foreign_ids = self._pad_tags(result.detections)
        result.detect_ms = (time.perf_counter() - t0) * 1e3
        self._use(state, result, kept, X_WB)
        if result.fit is None:
            state.misses += 1
        result.total_ms = (time.perf_counter() - start) * 1e3
        return result

    def _use(self, state, result, kept, X_WB):
        c = self.config
        if not kept:
            result.status = "no_tags"
            return
        fit = solve_pad_pose(kept, self.layout, self.K, c.max_reprojection_px, c.pixel_sigma_floor)
        if fit is None:
            result.status = "no_fit"
            return
        result.fit = fit
        t = result.capture_time
        state.misses = 0
        state.fits += 1
        state.last_fit_time = t
        state.last_range = float(np.linalg.norm(fit.X_CA.translation()))
        state.relative = PadRelative(X_CA=fit.X_CA, capture_time=t, visible=True)
        uv = pad_centre_pixel(fit.X_CA, self.K)
        if np.all(np.isfinite(uv)):
            state.pixel = np.array([uv[0], uv[1], 1.0])
        if X_WB is None:
            result.status = "no_state"
            return
        X_WC = self.camera.X_WC(X_WB)
        chosen = None
        for X_CA in (fit.X_CA, fit.alternative):
            if X_CA is None:
                continue
            X_WA = X_WC @ X_CA
            angle = normal_angle_from_vertical(X_WA.rotation())
            if math.isnan(result.normal_angle):
                result.normal_angle = angle
            if angle <= c.max_normal_angle:
                chosen, result.normal_angle = X_WA, angle
                break
        if chosen is None:
            result.status = "normal"
            return
        cov_W = covariance_in_world(fit.covariance, X_WC.rotation().matrix(),
                                    fit.X_CA.translation(), c.state_position_std,
                                    c.state_attitude_std)
        result.X_WA = chosen
        if not state.filter.update(t, chosen, cov_W):
            result.status = "stale"
            return
        X, v, cov, t_f = state.filter.estimate()
        if not (np.all(np.isfinite(X.GetAsMatrix4())) and np.all(np.isfinite(v))
                and np.all(np.isfinite(cov))):
            state.filter = make_filter(c)        # a filter gone non-finite restarts
            state.filter.update(t, chosen, cov_W)
            X, v, cov, t_f = state.filter.estimate()
        state.estimate = PadEstimate(X_WA=X, v_W=v, covariance=cov, t_last=t_f, visible=True,
                                     valid=True)
        result.status = "fit"
