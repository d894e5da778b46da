"""Meshcat overlays beside the plant's MeshcatVisualizer: each reference as it is issued, the
true (and estimated) trail of the vehicle.

Lines are static objects in Meshcat, so for a recorded replay each piece is hidden at time 0
and shown from the time it was drawn: the replay grows the trail and shows each plan when it
was made.
"""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Rgba
from pydrake.systems.framework import LeafSystem

from vioquad_drake.interfaces import STATE_SIZE
from vioquad_drake.references import HoverReference

KIND_COLOURS = {
    "takeoff": Rgba(0.2, 0.6, 1.0, 1.0),
    "search": Rgba(1.0, 0.75, 0.1, 1.0),
    "landing": Rgba(0.1, 0.85, 0.3, 1.0),
    "hold": Rgba(0.6, 0.6, 0.6, 1.0),
}
TRUE_COLOUR = Rgba(0.9, 0.15, 0.1, 1.0)
ESTIMATE_COLOUR = Rgba(0.6, 0.2, 0.9, 1.0)


class MeshcatOverlay(LeafSystem):
    """Inputs `true_state` (13), `reference`, optionally `state_estimate` (13)."""

    def __init__(self, meshcat, period: float, with_estimate: bool = False,
                 chunk_seconds: float = 1.0, prefix: str = "/overlay"):
        super().__init__()
        self._meshcat = meshcat
        self._prefix = prefix
        self._true_in = self.DeclareVectorInputPort("true_state", STATE_SIZE)
        self._reference_in = self.DeclareAbstractInputPort(
            "reference", AbstractValue.Make(HoverReference([0.0, 0.0, 0.0])))
        self._estimate_in = (self.DeclareVectorInputPort("state_estimate", STATE_SIZE)
                             if with_estimate else None)
        self._chunk_seconds = chunk_seconds
        self.DeclarePeriodicPublishEvent(period_sec=period, offset_sec=0.0, publish=self._publish)
        self.DeclareForcedPublishEvent(self._publish)
        self._reset()

    def _reset(self):
        self._seen_references = []
        self._trails = {"true": [], "estimate": []}
        self._chunk_index = {"true": 0, "estimate": 0}
        self._chunk_start = {"true": None, "estimate": None}

    def _show_from(self, path: str, t: float):
        """Hidden in the replay until t (a no-op unless Meshcat is recording)."""
        if t > 0:
            self._meshcat.SetProperty(path, "visible", False, time_in_recording=0.0)
        self._meshcat.SetProperty(path, "visible", True, time_in_recording=t)

    def _draw_reference(self, reference, t: float):
        k = len(self._seen_references)
        self._seen_references.append(reference)
        t_end = reference.t_end + (2.0 if reference.kind == "landing" else 0.0)
        times = np.linspace(max(reference.t0, t), max(t_end, t + 1e-3), 200)
        points = reference.sample_many(times)[0][:, 0:3].T
        path = f"{self._prefix}/reference/{k:03d}_{reference.kind}"
        self._meshcat.SetLine(path, points, 3.0, KIND_COLOURS.get(reference.kind, TRUE_COLOUR))
        self._show_from(path, t)

    def _extend_trail(self, name: str, point, t: float, colour):
        trail = self._trails[name]
        if self._chunk_start[name] is None:
            self._chunk_start[name] = t
        trail.append(point)
        path = f"{self._prefix}/trail_{name}/{self._chunk_index[name]:04d}"
        if len(trail) >= 2:
            self._meshcat.SetLine(path, np.array(trail).T, 2.0, colour)
        if t - self._chunk_start[name] >= self._chunk_seconds:
            self._show_from(path, self._chunk_start[name])
            self._chunk_index[name] += 1
            self._chunk_start[name] = t
            self._trails[name] = [point]   # the next piece starts where this one ended

    def _publish(self, context):
        t = context.get_time()
        reference = self._reference_in.Eval(context)
        if not any(reference.uid == r.uid for r in self._seen_references):
            self._draw_reference(reference, t)
        self._extend_trail("true", self._true_in.Eval(context)[0:3].copy(), t, TRUE_COLOUR)
        if self._estimate_in is not None and self._estimate_in.HasValue(context):
            estimate = self._estimate_in.Eval(context)[0:3]
            if np.all(np.isfinite(estimate)):
                self._extend_trail("estimate", estimate.copy(), t, ESTIMATE_COLOUR)

    def finish(self, t_end: float):
        """Show the last, unfinished trail pieces from their start in the replay."""
        for name in ("true", "estimate"):
            if self._chunk_start[name] is not None and len(self._trails[name]) >= 2:
                self._show_from(f"{self._prefix}/trail_{name}/{self._chunk_index[name]:04d}",
                                self._chunk_start[name])
