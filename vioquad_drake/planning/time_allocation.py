"""Landing-plan duration (docs/DESIGN.md, "The mission").

The thesis's heuristic: s_avg = |s_base exp(-mu clamp(v_z, -1, 1))|, t_dur = h / s_avg, with h the
camera-to-pad depth. It ignores the lateral offset and the speed and goes to zero with h, so the
plan's duration is floored:

  T = max(t_dur, T_min, lateral / v_max, |v_xy| / a_max).

The unfloored t_dur is what the regeneration rule compares with `regen_min_tdur`.
"""

from __future__ import annotations

import dataclasses

import numpy as np


def thesis_duration(depth: float, v_z: float, s_base: float, mu: float) -> float:
    """The thesis's t_dur = h / |s_base exp(-mu clamp(v_z, -1, 1))| (0 for h <= 0)."""
    s_avg = abs(s_base * np.exp(-mu * float(np.clip(v_z, -1.0, 1.0))))
    return max(float(depth), 0.0) / s_avg


@dataclasses.dataclass(frozen=True)
class Allocation:
    duration: float      # T, floored
    t_dur: float         # the thesis's unfloored value
    binding: str         # which term set T: "t_dur", "t_min", "lateral", "stop"


def landing_duration(depth: float, lateral: float, velocity, config) -> Allocation:
    """T for a landing plan: camera-to-pad depth h, horizontal body-to-target distance, the
    start velocity (3,), and a `scenario.PlannerConfig` (s_base, mu, t_min, v_max, a_max)."""
    v = np.asarray(velocity, dtype=float)
    t_dur = thesis_duration(depth, v[2], config.s_base, config.mu)
    terms = {"t_dur": t_dur, "t_min": config.t_min,
             "lateral": max(float(lateral), 0.0) / config.v_max,
             "stop": float(np.hypot(v[0], v[1])) / config.a_max}
    binding = max(terms, key=terms.get)
    return Allocation(duration=float(terms[binding]), t_dur=t_dur, binding=binding)
