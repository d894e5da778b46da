"""(4.21) along a plan: thrust within [tau_min, tau_max] and body rates within the envelope's
bounds, from the flatness map at dense times; the yaw term of the time allocation; the landing
heading nearest the current one under the pad's rotational symmetry."""

from __future__ import annotations

import dataclasses

import numpy as np

from vioquad_drake.core.flatness import flat_to_state

DENSE_RATE_HZ = 400.0
# Peak |yaw rate| over mean of the landing's min-acceleration yaw (start angle and rate, end
# angle, rate and acceleration fixed): 1.875 for the quartic of one segment, less with more.
YAW_PEAK_FACTOR = 1.9
YAW_RATE_SHARE = 0.85      # of omega_z_max the yaw itself may use (tilt adds to omega_z)


@dataclasses.dataclass(frozen=True)
class EnvelopeCheck:
    """Largest excess over each bound (<= 0: held), at `samples` dense times."""
    thrust_low: float
    thrust_high: float
    omega_xy: float
    omega_z: float
    samples: int

    @property
    def ok(self) -> bool:
        return max(self.thrust_low, self.thrust_high, self.omega_xy, self.omega_z) <= 0.0

    def worst(self) -> str:
        name, value = max(vars(self).items(), key=lambda kv: kv[1] if kv[0] != "samples" else -1e9)
        return f"{name} by {value:.3f}"


def dense_times(t0: float, T: float, rate_hz: float = DENSE_RATE_HZ) -> np.ndarray:
    return t0 + np.linspace(0.0, T, max(int(np.ceil(T * rate_hz)) + 1, 201))


def envelope_check(layout, C, yaw_coeffs, envelope, gravity: float, times) -> EnvelopeCheck:
    """Thrust and body rates of the plan (C position, yaw_coeffs yaw) at `times` against a
    config.planner_config.FlightEnvelope."""
    pos, vel, acc, jerk = (layout.evaluate(C, times, p) for p in range(4))
    yaw = layout.evaluate(yaw_coeffs, times, 0)[:, 0]
    yaw_rate = layout.evaluate(yaw_coeffs, times, 1)[:, 0]
    s = flat_to_state(pos, vel, acc, jerk, yaw, yaw_rate, gravity=gravity)
    return EnvelopeCheck(
        thrust_low=float(np.max(envelope.tau_min - s.tau)),
        thrust_high=float(np.max(s.tau - envelope.tau_max)),
        omega_xy=float(np.max(np.abs(s.omega[:, :2])) - envelope.omega_xy_max),
        omega_z=float(np.max(np.abs(s.omega[:, 2])) - envelope.omega_z_max),
        samples=len(times))


def yaw_duration(yaw_change: float, yaw_rate0: float, omega_z_max: float) -> float:
    """Shortest plan for a yaw change: its mean rate times the peak factor within
    YAW_RATE_SHARE of omega_z_max, plus the time to stop a start yaw rate."""
    rate = YAW_RATE_SHARE * omega_z_max
    return YAW_PEAK_FACTOR * abs(yaw_change) / rate + abs(yaw_rate0) / rate


def nearest_heading(yaw0: float, pad_yaw: float, symmetry: int = 1) -> float:
    """The end yaw nearest yaw0 among pad_yaw + 2 pi k / symmetry (the pad looks the same
    rotated by 2 pi / symmetry): yaw0 plus a change in [-pi / symmetry, pi / symmetry]."""
    step = 2.0 * np.pi / max(int(symmetry), 1)
    d = (pad_yaw - yaw0) % step
    return float(yaw0 + (d - step if d > step / 2 else d))


def layout_symmetry(tags, tol: float = 1e-6) -> int:
    """Largest N in (4, 2) such that rotating the pad's tags (positions, sizes, yaw mod 90 deg:
    square tags) by 2 pi / N about the pad centre gives the same set; else 1. Tag ids are not
    compared: the landing pose, not the decoding, is what the heading sets."""
    def key(p, size, yaw):
        turn = yaw % (np.pi / 2)
        turn = 0.0 if turn > np.pi / 2 - 1e-6 else turn
        return (round(p[0] / tol) * tol, round(p[1] / tol) * tol, round(size / tol) * tol,
                round(turn / tol) * tol)
    base = sorted(key(t.position, t.size, t.yaw) for t in tags)
    for n in (4, 2):
        a = 2 * np.pi / n
        c, s = np.cos(a), np.sin(a)
        rot = sorted(key((c * t.position[0] - s * t.position[1], s * t.position[0]
                          + c * t.position[1]), t.size, t.yaw + a) for t in tags)
        if np.allclose(np.array(rot, dtype=float), np.array(base, dtype=float), atol=10 * tol):
            return n
    return 1
