"""The barometer: pressure altitude of the body origin (z in W, 0 on the ground below take-off),
with white noise, a drifting offset and, optionally, the ground effect.

Discretised at dt = 1 / rate:
    y_k = z(t_k) + b_k + sigma_w n_k + g(h_k),       b_k = b_{k-1} + drift sqrt(dt) m_k,
n_k, m_k standard normal (the offset's variance grows as drift^2 t). g is the ground effect
(off by default): close to the surface the rotor wash raises the static pressure round the
vehicle, so the baro reads low (PX4's EKF2 answers it with a dead zone on negative baro
innovations, EKF2_GND_EFF_DZ, below EKF2_GND_MAX_HGT). Modelled as
    g(h) = -ground_effect_max (1 - h / ground_effect_height)^2   for h < ground_effect_height,
with h the height over the surface below (the ground, or the pad's top over the pad), whatever
the rotors do (no thrust dependence).

Defaults (BarometerConfig) are a MS5611's: 0.012 mbar RMS at its finest oversampling, about
0.1 m; a drift of 0.02 m/sqrt(s) (about 0.15 m in a minute, 1.2 m in an hour: weather and
self-heating).

Ports: in `true_state` (13), `pad_state` (13, the pad frame A: read only with the ground effect),
`noise` (2: [white, walk] standard normal from a Drake RandomSource, so `SetRandomContext` makes
it reproducible); out `barometer` (2): [altitude m, valid 0/1] (invalid before the first sample).
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from vioquad_drake.core.port_types import STATE_SIZE
from vioquad_drake.vehicle.rangefinder import pad_frame, surface_height

NOISE_SIZE = 2        # white, walk
_ALT, _VALID, _OFFSET = 0, 1, 2


def walk_step_std(drift: float, rate_hz: float) -> float:
    """Standard deviation of one sample period's offset increment, m."""
    return drift / math.sqrt(rate_hz)


def ground_effect_error(height: float, config) -> float:
    """g(h) of the module docstring, m (0 with the ground effect off)."""
    if not config.ground_effect or height >= config.ground_effect_height:
        return 0.0
    return -config.ground_effect_max * (1.0 - max(height, 0.0) / config.ground_effect_height) ** 2


def baro_sample(z, offset, noise, white_std: float, walk_std: float, ground_error=0.0):
    """One sample: (altitude, new offset). Vectorised over leading axes of z, offset, noise."""
    noise = np.asarray(noise, dtype=float)
    new_offset = np.asarray(offset, dtype=float) + walk_std * noise[..., 1]
    return np.asarray(z, dtype=float) + new_offset + white_std * noise[..., 0] + ground_error, \
        new_offset


class Barometer(LeafSystem):
    """See the module docstring. `config`: BarometerConfig; `pad_size`: the pad's side, m."""

    def __init__(self, config, pad_size: float = 1.0):
        super().__init__()
        self._config, self._pad_size = config, float(pad_size)
        self._white = float(config.noise_std)
        self._walk = walk_step_std(config.drift, config.rate_hz)
        self._state = self.DeclareVectorInputPort("true_state", STATE_SIZE)
        self._pad = self.DeclareVectorInputPort("pad_state", STATE_SIZE)
        self._noise = self.DeclareVectorInputPort("noise", NOISE_SIZE)
        self.DeclareDiscreteState(BasicVector([0.0, 0.0, 0.0]))   # altitude, valid, offset
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=1.0 / config.rate_hz, offset_sec=0.0,
                                                update=self._update)
        self.DeclareVectorOutputPort(
            "barometer", 2, lambda context, out: out.SetFromVector(
                context.get_discrete_state_vector().value()[_ALT:_VALID + 1]),
            prerequisites_of_calc={self.xd_ticket()})

    def _update(self, context, discrete_state):
        x = self._state.Eval(context)
        ground = 0.0
        if self._config.ground_effect:
            p_WA, R_WA = pad_frame(self._pad.Eval(context))
            h = x[2] - surface_height(x[0:3], p_WA, R_WA, self._pad_size)
            ground = ground_effect_error(h, self._config)
        offset = context.get_discrete_state_vector().value()[_OFFSET]
        altitude, offset = baro_sample(x[2], offset, self._noise.Eval(context), self._white,
                                       self._walk, ground)
        discrete_state.get_mutable_vector().SetFromVector([float(altitude), 1.0, float(offset)])
