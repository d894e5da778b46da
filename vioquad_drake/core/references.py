"""References implementing `Reference`: flat outputs mapped through differential flatness.

`PolynomialReference` wraps Drake `PiecewisePolynomial`s of position (3 rows) and yaw (1 row);
the planner's landing and search plans are of this type. The simple references here
(hover, rest-to-rest ramps and waypoint paths, a figure-eight) serve take-off, the
foundation's scripted mission and the tests.
"""

from __future__ import annotations

import abc
from typing import Sequence

import numpy as np
from pydrake.polynomial import Polynomial
from pydrake.trajectories import PiecewisePolynomial

from vioquad_drake.core.flatness import flat_to_state
from vioquad_drake.core.port_types import GRAVITY, KIND_HOLD, KIND_LANDING, Reference


class FlatReference(Reference):
    """A reference defined by flat outputs on [t0, t0 + duration].

    Subclasses implement `flat_outputs(times)` for times inside the interval, returning
    (pos, vel, acc, jerk) as (n, 3) and (yaw, yaw_rate) as (n,).
    """

    def __init__(self, t0: float, duration: float, kind: str, v_land: float = 0.3,
                 pad_velocity=(0.0, 0.0, 0.0), gravity: float = GRAVITY):
        super().__init__(t0, duration, kind)
        self.v_land = float(v_land)
        self.pad_velocity = np.asarray(pad_velocity, dtype=float)
        self.gravity = gravity

    @abc.abstractmethod
    def flat_outputs(self, times):
        """(pos, vel, acc, jerk) (n, 3) and (yaw, yaw_rate) (n,) at times inside the plan."""

    def end_velocity(self) -> np.ndarray:
        """Velocity held past the end: v_land down plus the pad's velocity, or rest."""
        if self.kind == KIND_LANDING:
            return self.pad_velocity + np.array([0.0, 0.0, -self.v_land])
        return np.zeros(3)

    def flat_outputs_extended(self, times):
        """Flat outputs at any time: clamped before t0, extended per kind after the end."""
        times = np.atleast_1d(np.asarray(times, dtype=float))
        inside = np.clip(times, self.t0, self.t_end)
        pos, vel, acc, jerk, yaw, yaw_rate = self.flat_outputs(inside)
        past = times > self.t_end
        if np.any(past):
            dt = (times[past] - self.t_end)[:, None]
            v_end = self.end_velocity()
            pos[past] = pos[past] + dt * v_end
            vel[past] = v_end
            acc[past] = 0.0
            jerk[past] = 0.0
            yaw_rate[past] = 0.0
        return pos, vel, acc, jerk, yaw, yaw_rate

    def sample_many(self, times):
        state = flat_to_state(*self.flat_outputs_extended(times), gravity=self.gravity)
        return state.model_state(), state.control()

    def position_many(self, times) -> np.ndarray:
        return self.flat_outputs_extended(times)[0]


class PolynomialReference(FlatReference):
    """Position (3 x 1) and yaw (1 x 1) PiecewisePolynomials over the same interval."""

    def __init__(self, position: PiecewisePolynomial, yaw: PiecewisePolynomial, kind: str,
                 **kwargs):
        if position.rows() != 3 or yaw.rows() != 1:
            raise ValueError("position must have 3 rows and yaw 1 row")
        t0, t1 = position.start_time(), position.end_time()
        if abs(yaw.start_time() - t0) > 1e-9 or abs(yaw.end_time() - t1) > 1e-9:
            raise ValueError("position and yaw must span the same interval")
        super().__init__(t0, t1 - t0, kind, **kwargs)
        self.position = position
        self.yaw = yaw
        self._pos_derivs = [position] + [position.derivative(k) for k in range(1, 4)]
        self._yaw_rate = yaw.derivative(1)

    def flat_outputs(self, times):
        p, v, a, j = (d.vector_values(times).T.copy() for d in self._pos_derivs)
        yaw = self.yaw.vector_values(times)[0].copy()
        yaw_rate = self._yaw_rate.vector_values(times)[0].copy()
        return p, v, a, j, yaw, yaw_rate


class HoverReference(FlatReference):
    """Hold a position and yaw from t0 on."""

    def __init__(self, position, yaw: float = 0.0, t0: float = 0.0, kind: str = KIND_HOLD):
        super().__init__(t0, 0.0, kind)
        self.hold_position = np.asarray(position, dtype=float)
        self.hold_yaw = float(yaw)

    def flat_outputs(self, times):
        n = len(times)
        zeros = np.zeros((n, 3))
        return (np.tile(self.hold_position, (n, 1)), zeros, zeros.copy(), zeros.copy(),
                np.full(n, self.hold_yaw), np.zeros(n))


# s(t) = 35 t^4 - 84 t^5 + 70 t^6 - 20 t^7: rest to rest with zero jerk at both ends.
_SMOOTHSTEP7 = np.array([0.0, 0.0, 0.0, 0.0, 35.0, -84.0, 70.0, -20.0])


def _smoothstep_segment(start, end, duration: float):
    """Polynomial column (object array) in local time from `start` to `end`."""
    scale = duration ** -np.arange(len(_SMOOTHSTEP7))
    shape = _SMOOTHSTEP7 * scale
    columns = []
    for a, b in zip(start, end):
        coeffs = (b - a) * shape
        coeffs[0] += a
        columns.append([Polynomial(list(coeffs))])
    return np.array(columns, dtype=object)


def rest_to_rest_reference(t0: float, waypoints: Sequence, yaws: Sequence[float],
                           durations: Sequence[float], kind: str, **kwargs) -> PolynomialReference:
    """Straight segments between waypoints, stopping at each (septic smoothstep)."""
    waypoints = [np.asarray(w, dtype=float) for w in waypoints]
    if len(waypoints) < 2 or len(yaws) != len(waypoints) or len(durations) != len(waypoints) - 1:
        raise ValueError("need >= 2 waypoints, a yaw per waypoint and a duration per segment")
    if min(durations) <= 0:
        raise ValueError(f"segment durations must be > 0, got {list(durations)}")
    breaks = t0 + np.concatenate([[0.0], np.cumsum(durations)])
    pos = [_smoothstep_segment(a, b, T) for a, b, T in zip(waypoints[:-1], waypoints[1:], durations)]
    yaw = [_smoothstep_segment([a], [b], T) for a, b, T in zip(yaws[:-1], yaws[1:], durations)]
    return PolynomialReference(PiecewisePolynomial(pos, list(breaks)),
                               PiecewisePolynomial(yaw, list(breaks)), kind, **kwargs)


def segment_duration(distance: float, speed: float, accel: float = 1.0,
                     minimum: float = 1.0) -> float:
    """A rest-to-rest duration for a septic smoothstep with the given mean speed.

    The septic smoothstep's peak speed is 35/16 of its mean and its peak acceleration
    about 7.5 distance / T^2; the duration honours both limits.
    """
    return max(minimum, distance / max(speed, 1e-6), np.sqrt(7.51 * distance / accel))


def line_reference(t0: float, start, end, speed: float, kind: str, yaw: float = 0.0,
                   end_yaw: float | None = None, **kwargs) -> PolynomialReference:
    start, end = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
    T = segment_duration(float(np.linalg.norm(end - start)), speed)
    return rest_to_rest_reference(t0, [start, end], [yaw, yaw if end_yaw is None else end_yaw],
                                  [T], kind, **kwargs)


class FigureEightReference(FlatReference):
    """Lemniscate of Gerono: x = L/2 sin(w t'), y = L/4 sin(2 w t'), t' = t - t0, fixed yaw.

    `length` is the extent along x; w is set so that the mean speed over a lap is `speed`.
    """

    def __init__(self, center, length: float = 2.0, speed: float = 1.0, t0: float = 0.0,
                 laps: float = 2.0, yaw: float = 0.0, kind: str = KIND_HOLD):
        self.center = np.asarray(center, dtype=float)
        self.a = length / 2.0
        self.b = length / 4.0
        s = np.linspace(0.0, 2 * np.pi, 4001)
        # Arc length of one lap at unit angular rate, for the mean speed.
        ds = np.hypot(self.a * np.cos(s), 2 * self.b * np.cos(2 * s))
        lap = np.trapezoid(ds, s)
        self.w = speed * 2 * np.pi / lap
        self.fixed_yaw = float(yaw)
        super().__init__(t0, laps * 2 * np.pi / self.w, kind)

    def flat_outputs(self, times):
        t = times - self.t0
        w, a, b = self.w, self.a, self.b
        n = len(t)
        out = []
        for k in range(4):
            # k-th derivatives of sin(w t) and sin(2 w t).
            sx = w ** k * np.sin(w * t + k * np.pi / 2)
            sy = (2 * w) ** k * np.sin(2 * w * t + k * np.pi / 2)
            d = np.zeros((n, 3))
            d[:, 0] = a * sx
            d[:, 1] = b * sy
            out.append(d)
        out[0] = out[0] + self.center
        return out[0], out[1], out[2], out[3], np.full(n, self.fixed_yaw), np.zeros(n)


def septic_coefficients(T: float, start, end) -> np.ndarray:
    """The 7th-order polynomial (8 coefficients, ascending, local time) with position,
    velocity, acceleration and jerk `start` (4,) at 0 and `end` (4,) at T."""
    from math import factorial
    M = np.zeros((8, 8))
    for k in range(4):
        M[k, k] = factorial(k)
        for i in range(k, 8):
            M[4 + k, i] = factorial(i) / factorial(i - k) * T ** (i - k)
    return np.linalg.solve(M, np.concatenate([start, end]))


def boundary_value_reference(t0: float, T: float, start, end, yaw0: float, yaw1: float,
                             kind: str, **kwargs) -> PolynomialReference:
    """One septic segment per axis between full boundary states.

    `start`, `end`: (4, 3) rows position, velocity, acceleration, jerk. Yaw moves rest to
    rest from yaw0 to yaw1 (unwrapped to the nearer direction).
    """
    start, end = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
    column = np.array([[Polynomial(list(septic_coefficients(T, start[:, i], end[:, i])))]
                       for i in range(3)], dtype=object)
    yaw1 = yaw0 + np.arctan2(np.sin(yaw1 - yaw0), np.cos(yaw1 - yaw0))
    return PolynomialReference(PiecewisePolynomial([column], [t0, t0 + T]),
                               PiecewisePolynomial([_smoothstep_segment([yaw0], [yaw1], T)],
                                                   [t0, t0 + T]), kind, **kwargs)
