"""The thrust map of thesis 5.1 (Figure 5.3): mass-normalised thrust tau (m/s^2) -> PX4's
normalised thrust in [0, 1], a cubic c0 + c1 tau + c2 tau^2 + c3 tau^3, clamped.

`ThrustMap` is used both ways: the MAVLink interface maps `control`'s tau forward, the PX4 peer
maps a received thrust back through the inverse (the map must be increasing over the range it
is used on). `fit_thrust_map` is the least-squares fit of tools/fit_thrust_map.py.
"""

import dataclasses

import numpy as np


@dataclasses.dataclass
class ThrustMap:
    coefficients: np.ndarray          # [c0, c1, c2, c3]
    tau_max: float = 40.0             # range the inverse is tabulated on, m/s^2

    def __post_init__(self):
        c = np.asarray(self.coefficients, dtype=float)
        if c.shape != (4,) or not np.all(np.isfinite(c)):
            raise ValueError(f"thrust map: expected 4 finite coefficients, got {self.coefficients}")
        self.coefficients = c
        # The inverse as a table over the part of the range the map is increasing on.
        taus = np.linspace(0.0, self.tau_max, 4001)
        values = np.polynomial.polynomial.polyval(taus, c)
        increasing = np.diff(values) > 0
        if not increasing[0]:
            raise ValueError(f"thrust map {list(c)} does not increase at tau = 0")
        stop = len(increasing) if increasing.all() else int(np.argmin(increasing))
        self._taus, self._values = taus[:stop + 1], values[:stop + 1]
        if self._values[-1] < 1.0 and stop + 1 < len(taus):
            raise ValueError(f"thrust map {list(c)} stops increasing at tau = "
                             f"{self._taus[-1]:.2f} m/s^2 (thrust {self._values[-1]:.3f} < 1)")

    def thrust(self, tau):
        """tau (m/s^2) -> PX4 thrust in [0, 1]; a NaN tau gives 0 (never a NaN setpoint)."""
        tau = np.asarray(tau, dtype=float)
        value = np.polynomial.polynomial.polyval(np.nan_to_num(tau, nan=0.0), self.coefficients)
        return np.clip(value, 0.0, 1.0) if value.ndim else float(np.clip(value, 0.0, 1.0))

    def tau(self, thrust):
        """PX4 thrust in [0, 1] -> tau (m/s^2), the inverse on the increasing branch."""
        thrust = np.clip(np.asarray(thrust, dtype=float), 0.0, 1.0)
        out = np.interp(thrust, self._values, self._taus)
        return out if out.ndim else float(out)


def fit_thrust_map(tau, thrust, degree: int = 3):
    """Least-squares thrust = sum c_k tau^k; returns (coefficients, rms of thrust residuals).

    tau (from the accelerometer) is the noisy variable and the thrust setpoint the exact one,
    so tau is regressed on thrust (unbiased), and the forward polynomial is then fitted to that
    curve over the data's thrust range. A direct fit of thrust on noisy tau is biased flat
    (regression dilution), the more so at the ends of the range.
    """
    tau, thrust = np.asarray(tau, dtype=float), np.asarray(thrust, dtype=float)
    keep = np.isfinite(tau) & np.isfinite(thrust)
    if keep.sum() < 4 * (degree + 1):
        raise ValueError(f"thrust-map fit: {keep.sum()} usable samples, need at least "
                         f"{4 * (degree + 1)}")
    tau, thrust = tau[keep], thrust[keep]
    P = np.polynomial.polynomial
    inverse = P.polyfit(thrust, tau, degree)
    grid = np.linspace(np.percentile(thrust, 0.5), np.percentile(thrust, 99.5), 400)
    coefficients = P.polyfit(P.polyval(grid, inverse), grid, degree)
    residual = thrust - P.polyval(tau, coefficients)
    return coefficients, float(np.sqrt(np.mean(residual ** 2)))
