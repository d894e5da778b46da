"""The downward rangefinder: a single-point lidar at the body origin looking along -z_B, over the
ground plane z = 0 and the landing pad (a box from the pad's top surface down to the ground,
so a raised or moving pad is seen at its top and a beam passing its side hits the side).

Ports: in `true_state` (13: [r_W, v_W, q_WB, omega_B]), `pad_state` (13: the pad frame A, origin
at the centre of its top surface, as SimVehicle's `true_pad_state`), `noise` (3: standard normal
samples from a Drake RandomSource, so `SetRandomContext` makes them reproducible); out
`rangefinder` (2): [range along the beam m, valid 0/1], the range 0 when invalid.

A sample is invalid when the true range is outside [min_range, max_range], when the beam is
more than max_tilt from vertical, at random (dropout_fraction), and with probability
edge_dropout_probability when the beam's footprint (cone of beam_half_angle) straddles the pad's
edge: a single-point lidar then gets a mixed return or none. The noise std is a + b range.
Walls and obstacles are not seen (the flight area is open over the ground and the pad).
The dropout draws are uniform through the normal CDF of two of the noise samples.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from vioquad_drake.config.loader import ScenarioError
from vioquad_drake.core.port_types import STATE_SIZE
from vioquad_drake.core.rotations import quat_to_rotation

NOISE_SIZE = 3        # range noise, random dropout, edge dropout
_BEAM_B = np.array([0.0, 0.0, -1.0])


def check_config(config, key: str = "sensors.rangefinder") -> None:
    if not config.min_range < config.max_range:
        raise ScenarioError(f"key '{key}.min_range': expected < max_range ({config.max_range}), "
                            f"got {config.min_range}")


def normal_cdf(x: float) -> float:
    """A standard normal sample as a uniform one on [0, 1]."""
    return 0.5 * (1.0 + math.erf(x / math.sqrt(2.0)))


def beam_direction(q_WB) -> np.ndarray:
    """The beam (-z_B) in W for the body attitude q_WB [w, x, y, z]."""
    q = np.asarray(q_WB, dtype=float)
    return quat_to_rotation(q / np.linalg.norm(q)) @ _BEAM_B


def tilt_angle(d_W) -> float:
    """The beam's angle from straight down, rad."""
    return math.acos(float(np.clip(-d_W[2], -1.0, 1.0)))


def _slab_entry(p, d, lo, hi) -> float:
    """Where the ray p + t d (t >= 0) enters the box [lo, hi] (inf: it misses it)."""
    t_in, t_out = 0.0, math.inf
    for i in range(3):
        if abs(d[i]) < 1e-12:
            if p[i] < lo[i] or p[i] > hi[i]:
                return math.inf
            continue
        t1, t2 = (lo[i] - p[i]) / d[i], (hi[i] - p[i]) / d[i]
        t_in, t_out = max(t_in, min(t1, t2)), min(t_out, max(t1, t2))
    return t_in if t_in <= t_out else math.inf


def outline_distance(xy_A, half: float) -> float:
    """Horizontal distance from a point (pad frame) to the pad's square outline."""
    a = np.abs(np.asarray(xy_A, dtype=float)[:2])
    outside = np.maximum(a - half, 0.0)
    if np.any(outside > 0.0):
        return float(np.linalg.norm(outside))
    return float(half - a.max())


def pad_frame(pad_state):
    """(p_WA, R_WA) from a pad 13-state."""
    q = np.asarray(pad_state[6:10], dtype=float)
    return np.asarray(pad_state[0:3], dtype=float), quat_to_rotation(q / np.linalg.norm(q))


def beam_hit(p_W, d_W, p_WA, R_WA, pad_size: float) -> tuple:
    """(range to the first surface along the beam, distance of the hit point from the pad's
    outline); (inf, inf) for a beam that never comes down. The pad is the box of side
    pad_size from its top surface (frame A at p_WA, R_WA) down to the ground."""
    p_W, d_W = np.asarray(p_W, dtype=float), np.asarray(d_W, dtype=float)
    if d_W[2] > -1e-9:
        return math.inf, math.inf
    t_ground = max(p_W[2], 0.0) / -d_W[2]
    p_A, d_A = R_WA.T @ (p_W - p_WA), R_WA.T @ d_W
    half, depth = pad_size / 2.0, max(float(p_WA[2]), 0.0)
    t_pad = _slab_entry(p_A, d_A, (-half, -half, -depth), (half, half, 0.0))
    t = min(t_ground, t_pad)
    return t, outline_distance(p_A + t * d_A, half)


def surface_height(p_W, p_WA, R_WA, pad_size: float) -> float:
    """The top of what lies below p_W: the pad's surface over its footprint, else the ground."""
    p_A = R_WA.T @ (np.asarray(p_W, dtype=float) - p_WA)
    inside = np.all(np.abs(p_A[:2]) <= pad_size / 2.0)
    return max(float(p_WA[2]), 0.0) if inside else 0.0


def footprint_radius(true_range: float, tilt: float, half_angle: float) -> float:
    """The beam's footprint radius on a level surface (its long semi-axis when tilted)."""
    return true_range * math.tan(half_angle) / max(math.cos(tilt), 1e-6)


def rangefinder_sample(true_range: float, tilt: float, edge_distance: float, noise,
                       config) -> tuple:
    """One sample (range m, valid 0/1) from the true geometry and noise (3, standard normal)."""
    c = config
    if not (math.isfinite(true_range) and tilt <= c.max_tilt
            and c.min_range <= true_range <= c.max_range):
        return 0.0, 0.0
    if normal_cdf(noise[1]) < c.dropout_fraction:
        return 0.0, 0.0
    if (edge_distance <= footprint_radius(true_range, tilt, c.beam_half_angle)
            and normal_cdf(noise[2]) < c.edge_dropout_probability):
        return 0.0, 0.0
    sigma = c.noise_std + c.noise_per_metre * true_range
    return max(true_range + sigma * float(noise[0]), 0.0), 1.0


def measure(true_state, pad_state, noise, config, pad_size: float) -> tuple:
    """(range, valid) for the vehicle's and the pad's 13-states."""
    d_W = beam_direction(true_state[6:10])
    p_WA, R_WA = pad_frame(pad_state)
    true_range, edge = beam_hit(true_state[0:3], d_W, p_WA, R_WA, pad_size)
    return rangefinder_sample(true_range, tilt_angle(d_W), edge, noise, config)


class Rangefinder(LeafSystem):
    """See the module docstring. `config`: RangefinderConfig; `pad_size`: the pad's side, m."""

    def __init__(self, config, pad_size: float):
        super().__init__()
        check_config(config)
        self._config, self._pad_size = config, float(pad_size)
        self._state = self.DeclareVectorInputPort("true_state", STATE_SIZE)
        self._pad = self.DeclareVectorInputPort("pad_state", STATE_SIZE)
        self._noise = self.DeclareVectorInputPort("noise", NOISE_SIZE)
        self.DeclareDiscreteState(BasicVector([0.0, 0.0]))       # invalid before the first
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=1.0 / config.rate_hz, offset_sec=0.0,
                                                update=self._update)
        self.DeclareVectorOutputPort(
            "rangefinder", 2, lambda context, out: out.SetFromVector(
                context.get_discrete_state_vector().value()),
            prerequisites_of_calc={self.xd_ticket()})

    def _update(self, context, discrete_state):
        r, valid = measure(self._state.Eval(context), self._pad.Eval(context),
                           self._noise.Eval(context), self._config, self._pad_size)
        discrete_state.get_mutable_vector().SetFromVector([r, valid])
