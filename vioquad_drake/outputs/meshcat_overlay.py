"""Meshcat overlays beside the plant's MeshcatVisualizer: each reference as it is issued
(earlier landing plans faded), the true trail coloured by the mission mode, the estimated
trail, the pad estimate and the MPC's predicted horizon.

Lines are static objects in Meshcat, so for a recorded replay each piece is hidden at time 0
and shown from the time it was drawn; fading swaps a plan for a pale copy. The pad estimate and
the horizon points are objects whose transforms are animated.
"""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Box, Rgba, Sphere
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

from vioquad_drake.core.port_types import MODES, STATE_SIZE, PadEstimate
from vioquad_drake.core.references import HoverReference

KIND_COLOURS = {
    "takeoff": Rgba(0.2, 0.6, 1.0, 1.0),
    "search": Rgba(1.0, 0.75, 0.1, 1.0),
    "landing": Rgba(0.1, 0.85, 0.3, 1.0),
    "hold": Rgba(0.6, 0.6, 0.6, 1.0),
}
FADED = Rgba(0.55, 0.75, 0.6, 0.35)
ESTIMATE_COLOUR = Rgba(0.6, 0.2, 0.9, 1.0)
HORIZON_COLOUR = Rgba(1.0, 0.3, 0.8, 0.9)
PAD_ESTIMATE_COLOUR = Rgba(0.1, 0.4, 1.0, 0.5)
# The true trail's colour tells the mode (see README, "Meshcat replay").
MODE_COLOURS = {
    "idle": Rgba(0.5, 0.5, 0.5, 1), "takeoff": Rgba(0.2, 0.6, 1.0, 1),
    "hover": Rgba(0.5, 0.5, 0.5, 1), "waypoints": Rgba(1.0, 0.75, 0.1, 1),
    "search": Rgba(1.0, 0.75, 0.1, 1), "plan_landing": Rgba(0.1, 0.85, 0.3, 1),
    "landing": Rgba(0.9, 0.15, 0.1, 1), "regain_view": Rgba(1.0, 0.4, 0.0, 1),
    "recenter": Rgba(1.0, 0.4, 0.0, 1), "slow_down": Rgba(1.0, 0.4, 0.0, 1),
    "abort_land": Rgba(0.4, 0.0, 0.0, 1),
    "fallback_pad_relative": Rgba(0.8, 0.0, 0.8, 1), "fallback_descend": Rgba(0.4, 0.0, 0.4, 1),
    "autopilot_land": Rgba(0.4, 0.0, 0.4, 1),
    "landed": Rgba(0.2, 0.2, 0.2, 1), "aborted": Rgba(0.2, 0.2, 0.2, 1),
}


class MeshcatOverlay(LeafSystem):
    """Inputs `true_state` (13), `reference`; optional `state_estimate` (13), `mode` (1),
    `pad_estimate`, `horizon` (3 (N + 1))."""

    def __init__(self, meshcat, period: float, with_estimate: bool = False,
                 chunk_seconds: float = 1.0, prefix: str = "/overlay", with_mode: bool = False,
                 with_pad_estimate: bool = False, horizon_size: int = 0, pad_size: float = 1.0):
        super().__init__()
        self._meshcat = meshcat
        self._prefix = prefix
        self._true_in = self.DeclareVectorInputPort("true_state", STATE_SIZE)
        self._reference_in = self.DeclareAbstractInputPort(
            "reference", AbstractValue.Make(HoverReference([0.0, 0.0, 0.0])))
        self._estimate_in = (self.DeclareVectorInputPort("state_estimate", STATE_SIZE)
                             if with_estimate else None)
        self._mode_in = self.DeclareVectorInputPort("mode", 1) if with_mode else None
        self._pad_in = (self.DeclareAbstractInputPort("pad_estimate",
                                                      AbstractValue.Make(PadEstimate()))
                        if with_pad_estimate else None)
        self._horizon_in = (self.DeclareVectorInputPort("horizon", 3 * horizon_size)
                            if horizon_size else None)
        self._horizon_size = horizon_size
        self._pad_size = pad_size
        self._chunk_seconds = chunk_seconds
        self.DeclarePeriodicPublishEvent(period_sec=period, offset_sec=0.0, publish=self._publish)
        self._seen_references = []
        self._landing_paths = []
        self._trails = {"true": [], "estimate": []}
        self._chunk_index = {"true": 0, "estimate": 0}
        self._chunk_start = {"true": None, "estimate": None}
        self._chunk_mode = None
        self._objects_made = False

    def _show_from(self, path: str, t: float):
        """Hidden in the replay until t (a no-op unless Meshcat is recording)."""
        if t > 0:
            self._meshcat.SetProperty(path, "visible", False, time_in_recording=0.0)
        self._meshcat.SetProperty(path, "visible", True, time_in_recording=t)

    def _hide_from(self, path: str, t: float):
        self._meshcat.SetProperty(path, "visible", False, time_in_recording=t)

    def _draw_reference(self, reference, t: float):
        k = len(self._seen_references)
        self._seen_references.append(reference.uid)
        t_end = reference.t_end + (2.0 if reference.kind == "landing" else 0.0)
        times = np.linspace(max(reference.t0, t), max(t_end, t + 1e-3), 200)
        points = reference.sample_many(times)[0][:, 0:3].T
        path = f"{self._prefix}/reference/{k:03d}_{reference.kind}"
        self._meshcat.SetLine(path, points, 3.0, KIND_COLOURS.get(reference.kind, FADED))
        self._show_from(path, t)
        if reference.kind == "landing":
            # Earlier landing plans fade: the bright line goes, a pale copy stays.
            for entry in self._landing_paths:
                if not entry["faded"]:
                    self._meshcat.SetLine(entry["path"] + "_faded", entry["points"], 2.0, FADED)
                    self._show_from(entry["path"] + "_faded", t)
                    self._hide_from(entry["path"], t)
                    entry["faded"] = True
            self._landing_paths.append({"path": path, "points": points, "faded": False})

    def _colour(self, name):
        if name == "estimate":
            return ESTIMATE_COLOUR
        return MODE_COLOURS.get(self._chunk_mode, MODE_COLOURS["idle"])

    def _close_chunk(self, name: str, t: float, point):
        path = f"{self._prefix}/trail_{name}/{self._chunk_index[name]:04d}"
        if len(self._trails[name]) >= 2:
            self._show_from(path, self._chunk_start[name])
        self._chunk_index[name] += 1
        self._chunk_start[name] = t
        self._trails[name] = [point]   # the next piece starts where this one ended

    def _extend_trail(self, name: str, point, t: float, mode=None):
        if self._chunk_start[name] is None:
            self._chunk_start[name] = t
            if name == "true":
                self._chunk_mode = mode
        if name == "true" and mode != self._chunk_mode:
            self._trails[name].append(point)
            self._draw_chunk(name)
            self._close_chunk(name, t, point)
            self._chunk_mode = mode
            return
        self._trails[name].append(point)
        self._draw_chunk(name)
        if t - self._chunk_start[name] >= self._chunk_seconds:
            self._close_chunk(name, t, point)

    def _draw_chunk(self, name):
        if len(self._trails[name]) >= 2:
            path = f"{self._prefix}/trail_{name}/{self._chunk_index[name]:04d}"
            self._meshcat.SetLine(path, np.array(self._trails[name]).T, 2.0, self._colour(name))

    def _make_objects(self):
        self._objects_made = True
        if self._pad_in is not None:
            self._meshcat.SetObject(f"{self._prefix}/pad_estimate",
                                    Box(self._pad_size, self._pad_size, 0.01), PAD_ESTIMATE_COLOUR)
            self._meshcat.SetProperty(f"{self._prefix}/pad_estimate", "visible", False,
                                      time_in_recording=0.0)
        for i in range(self._horizon_size):
            self._meshcat.SetObject(f"{self._prefix}/horizon/{i:02d}", Sphere(0.02), HORIZON_COLOUR)

    def _publish(self, context):
        if not self._objects_made:
            self._make_objects()
        t = context.get_time()
        reference = self._reference_in.Eval(context)
        if reference.uid not in self._seen_references:
            self._draw_reference(reference, t)
        mode = MODES[int(self._mode_in.Eval(context)[0])] if self._mode_in is not None else None
        self._extend_trail("true", self._true_in.Eval(context)[0:3].copy(), t, mode)
        if self._estimate_in is not None:
            estimate = self._estimate_in.Eval(context)[0:3]
            if np.all(np.isfinite(estimate)):
                self._extend_trail("estimate", estimate.copy(), t)
        if self._pad_in is not None:
            pad = self._pad_in.Eval(context)
            if pad.valid:
                path = f"{self._prefix}/pad_estimate"
                self._meshcat.SetTransform(path, pad.X_WA @ RigidTransform([0, 0, 0.01]),
                                           time_in_recording=t)
                self._meshcat.SetProperty(path, "visible", True, time_in_recording=t)
        if self._horizon_in is not None:
            points = self._horizon_in.Eval(context).reshape(-1, 3)
            for i, p in enumerate(points):
                if np.all(np.isfinite(p)):
                    self._meshcat.SetTransform(f"{self._prefix}/horizon/{i:02d}",
                                               RigidTransform(p), time_in_recording=t)

    def finish(self, t_end: float):
        """Show the last, unfinished trail pieces from their start in the replay."""
        for name in ("true", "estimate"):
            if self._chunk_start[name] is not None and len(self._trails[name]) >= 2:
                self._show_from(f"{self._prefix}/trail_{name}/{self._chunk_index[name]:04d}",
                                self._chunk_start[name])
