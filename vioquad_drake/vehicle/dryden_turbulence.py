"""Dryden turbulence (MIL-F-8785C, low altitude) as a seeded discrete shaping filter.

Spectra over the spatial frequency Omega (rad/m), one-sided, integrating to sigma^2:
  Phi_u = sigma_u^2 (2 L_u / pi) / (1 + (L_u Omega)^2)
  Phi_v = sigma_v^2 (L_v / pi) (1 + 3 (L_v Omega)^2) / (1 + (L_v Omega)^2)^2,  w likewise.
Low altitude (h in ft, held at 10 ft below 10 ft): L_w = h, L_u = L_v = h / (0.177 +
0.000823 h)^1.2, sigma_w = 0.1 W20, sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4.
Axes: u along the mean wind (W x in calm air), v horizontal across it, w up.

Frozen turbulence: the vehicle flies through the field at its airspeed V, so a step of dt
covers V dt of it. Each filter runs in its own normalised distance s = X / L with unit output
variance, discretised exactly for the step ds = V dt / L (state transition and noise
covariance in closed form), so the statistics hold for any V and h. V is held at least at a
reference airspeed: in hover in calm air the field would otherwise never move.

The white noise of step k is drawn from a generator seeded by (seed, k): a pure function of
the seed and the step, so the system's only state is in the Context.
"""

import functools
import math

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

FOOT = 0.3048
MIN_ALTITUDE_FT = 10.0
SQRT3 = math.sqrt(3.0)


def low_altitude_scales(h_m: float):
    """(L_u, L_v, L_w) in m and sigma_u / sigma_w at height h (m), clamped below 10 ft."""
    h = max(h_m / FOOT, MIN_ALTITUDE_FT)
    h = min(h, 1000.0)                          # the low-altitude model's upper end
    base = 0.177 + 0.000823 * h
    L_uv = h / base ** 1.2 * FOOT
    return L_uv, L_uv, h * FOOT, 1.0 / base ** 0.4


def dryden_sigmas(h_m: float, w20: float = 0.0, sigma: float = 0.0) -> np.ndarray:
    """(sigma_u, sigma_v, sigma_w) in m/s at height h: from W20 (sigma_w = 0.1 W20), or from
    the horizontal sigma given directly."""
    ratio = low_altitude_scales(h_m)[3]
    if sigma > 0.0:
        return np.array([sigma, sigma, sigma / ratio])
    sigma_w = 0.1 * w20
    return np.array([sigma_w * ratio, sigma_w * ratio, sigma_w])


def dryden_psd(omega, sigma: float, L: float, V: float, longitudinal: bool) -> np.ndarray:
    """One-sided temporal PSD (m^2/s^2 per rad/s) at omega (rad/s), airspeed V."""
    x = L * np.asarray(omega, dtype=float) / V
    if longitudinal:
        return sigma ** 2 * (2.0 * L / (math.pi * V)) / (1.0 + x ** 2)
    return sigma ** 2 * (L / (math.pi * V)) * (1.0 + 3.0 * x ** 2) / (1.0 + x ** 2) ** 2


def _second_order_step(x1: float, x2: float, n1: float, n2: float, ds: float):
    """Exact step of A = [[0, 1], [-1, -2]], B = [0, 1]^T over ds: x+ = Ad x + chol(Q) n with
    Ad = exp(-ds) [[1 + ds, ds], [-ds, 1 - ds]] and Q = (I - Ad Ad^T) / 4 (the stationary
    covariance is I / 4, so C = [1, sqrt 3] has unit output variance). Scalars: it runs every
    step."""
    e = math.exp(-ds)
    a11, a12, a21, a22 = e * (1.0 + ds), e * ds, -e * ds, e * (1.0 - ds)
    q11 = (1.0 - a11 * a11 - a12 * a12) / 4.0
    q21 = -(a21 * a11 + a22 * a12) / 4.0
    q22 = (1.0 - a21 * a21 - a22 * a22) / 4.0
    l11 = math.sqrt(max(q11, 0.0))
    l21 = q21 / l11 if l11 > 1e-150 else 0.0
    l22 = math.sqrt(max(q22 - l21 * l21, 0.0))
    return (a11 * x1 + a12 * x2 + l11 * n1,
            a21 * x1 + a22 * x2 + l21 * n1 + l22 * n2)


def dryden_step(x, noise, ds_u: float, ds_v: float, ds_w: float) -> np.ndarray:
    """One exact step of the three normalised filters. x = [u, v1, v2, w1, w2] (u: first
    order, v and w: second order), noise 5 standard normals, ds_* the distance covered over
    each axis's length scale. Returns the new state."""
    a = math.exp(-ds_u)
    u = a * float(x[0]) + math.sqrt(max(1.0 - a * a, 0.0)) * float(noise[0])
    v = _second_order_step(float(x[1]), float(x[2]), float(noise[1]), float(noise[2]), ds_v)
    w = _second_order_step(float(x[3]), float(x[4]), float(noise[3]), float(noise[4]), ds_w)
    return np.array([u, v[0], v[1], w[0], w[1]])


def dryden_output(x) -> np.ndarray:
    """The unit-variance outputs (u, v, w) of the normalised filters' state."""
    return np.array([x[0], x[1] + SQRT3 * x[2], x[3] + SQRT3 * x[4]])


def stationary_state(noise) -> np.ndarray:
    """A draw from the filters' stationary distribution (u: 1, v and w: I / 4)."""
    return np.concatenate([[noise[0]], 0.5 * np.asarray(noise[1:5])])


def wind_axes(mean_W) -> np.ndarray:
    """3x3, columns u, v, w in W: u along the mean wind's horizontal part (W x if calm)."""
    h = np.array([mean_W[0], mean_W[1], 0.0])
    n = float(np.linalg.norm(h))
    u = h / n if n > 1e-9 else np.array([1.0, 0.0, 0.0])
    w = np.array([0.0, 0.0, 1.0])
    return np.column_stack([u, np.cross(w, u), w])


NOISE_BLOCK = 4096


@functools.lru_cache(maxsize=8)
def _noise_block(seed: int, block: int) -> np.ndarray:
    return np.random.default_rng([seed, block]).standard_normal((NOISE_BLOCK, 5))


def step_noise(seed: int, k: int) -> np.ndarray:
    """The 5 standard normals of step k: a pure function of (seed, k), drawn in blocks."""
    return _noise_block(int(seed), int(k) // NOISE_BLOCK)[int(k) % NOISE_BLOCK]


class DrydenTurbulence(LeafSystem):
    """Input `plant_state` (13, Drake's floating body: q, p, omega_W, v_W); output
    `wind_velocity` (3): the air's velocity in W, the mean plus the turbulence at the
    vehicle. State: the five filter states and the step counter."""

    def __init__(self, wind_config, seed: int):
        super().__init__()
        tc = wind_config.turbulence
        self._mean = np.asarray(wind_config.mean, dtype=float)
        self._axes = wind_axes(self._mean)
        self._w20, self._sigma = tc.w20_mps(), float(tc.sigma)
        self._v_ref = float(tc.reference_airspeed)
        self._dt = 1.0 / tc.rate_hz
        self._seed = int(seed)
        self._enabled = tc.enabled
        self._plant_state = self.DeclareVectorInputPort("plant_state", 13)
        # [filter state (5), step, turbulence in W (3)]: the first draw is stationary.
        initial = np.zeros(9)
        if self._enabled:
            initial[0:5] = stationary_state(step_noise(self._seed, 0))
            initial[5] = 1.0
            initial[6:9] = self._turbulence_W(initial[0:5], h=MIN_ALTITUDE_FT * FOOT)
            self.DeclarePeriodicDiscreteUpdateEvent(period_sec=self._dt, offset_sec=0.0,
                                                    update=self._update)
        self._state = self.DeclareDiscreteState(BasicVector(initial))
        self.DeclareVectorOutputPort(
            "wind_velocity", 3,
            lambda context, out: out.SetFromVector(
                self._mean + context.get_discrete_state(self._state).get_value()[6:9]),
            prerequisites_of_calc={self.xd_ticket()})

    def _turbulence_W(self, x, h: float) -> np.ndarray:
        return self._axes @ (dryden_sigmas(h, self._w20, self._sigma) * dryden_output(x))

    def _update(self, context, discrete_state):
        s = context.get_discrete_state(self._state).get_value()
        q = self._plant_state.Eval(context)
        h, v = float(q[6]), q[10:13]
        V = max(float(np.linalg.norm(v - self._mean)), self._v_ref)
        L_u, L_v, L_w, _ = low_altitude_scales(h)
        step = V * self._dt
        k = int(s[5])
        x = dryden_step(s[0:5], step_noise(self._seed, k), step / L_u, step / L_v, step / L_w)
        discrete_state.get_mutable_vector(self._state).SetFromVector(
            np.concatenate([x, [k + 1], self._turbulence_W(x, h)]))
