"""The `vehicle.wind` and `vehicle.aero` sections: the air the simulated vehicle flies in and the
drag it feels from its airspeed (a section of its own: the hardware vehicle never reads it).

Wind is a velocity of the air in W, a mean plus Dryden turbulence (MIL-F-8785C, low altitude);
the force on the vehicle comes from its airspeed through rotor drag and body drag.
"""

import dataclasses
import math

from vioquad_drake.config.loader import field, list_default as _vec

KNOT = 0.514444                       # m/s
# MIL-F-8785C's low-altitude intensities: the wind speed at 20 ft, W20.
W20_OF_INTENSITY_KT = {"light": 15.0, "moderate": 30.0, "severe": 45.0}

_FORCE_KEYS = ("the wind is now air, not a force: 'vehicle.wind.mean' (m/s in W) and "
               "'vehicle.wind.turbulence' (intensity, w20 or sigma); the force comes from the "
               "airspeed through 'vehicle.aero'")


@dataclasses.dataclass
class TurbulenceConfig:
    """Dryden turbulence (MIL-F-8785C low-altitude spectra and length scales). Its strength is
    one of: `intensity` (the standard's W20 of 15, 30 or 45 kt), `w20` (m/s), or `sigma`
    (horizontal RMS, m/s); all empty or zero: no turbulence."""
    intensity: str = field("", choices=("", "light", "moderate", "severe"),
                           doc="MIL-F-8785C: light W20 = 15 kt, moderate 30 kt, severe 45 kt")
    w20: float = field(0.0, min=0.0, max=40.0, doc="wind speed at 20 ft that sets sigma_w = "
                       "0.1 W20 and sigma_u = sigma_v from the standard's ratio, m/s")
    sigma: float = field(0.0, min=0.0, max=10.0, doc="horizontal RMS sigma_u = sigma_v given "
                         "directly (sigma_w from the standard's ratio at the altitude), m/s")
    reference_airspeed: float = field(1.0, min=0.1, max=30.0, doc="least airspeed that carries "
                                      "the frozen turbulence past the vehicle (hover), m/s")
    rate_hz: float = field(100.0, min=10.0, max=1000.0, doc="update rate of the filters, Hz")

    def validate(self, key: str = "vehicle.wind.turbulence"):
        given = [name for name, v in (("intensity", self.intensity), ("w20", self.w20),
                                      ("sigma", self.sigma)) if v]
        if len(given) > 1:
            raise ValueError(f"key '{key}': give one of intensity, w20 or sigma, got "
                             f"{' and '.join(given)}")

    def w20_mps(self) -> float:
        """W20 of `intensity` or `w20` (0: none or `sigma` given directly)."""
        if self.intensity:
            return W20_OF_INTENSITY_KT[self.intensity] * KNOT
        return float(self.w20)

    @property
    def enabled(self) -> bool:
        return bool(self.intensity or self.w20 > 0.0 or self.sigma > 0.0)


@dataclasses.dataclass
class WindConfig:
    mean: list[float] = field(default_factory=_vec(0.0, 0.0, 0.0), length=3,
                              doc="mean velocity of the air in W (x, y, z), m/s")
    turbulence: TurbulenceConfig = field(default_factory=TurbulenceConfig,
                                         doc="Dryden turbulence on top of the mean")

    # Keys of the old force model: a load that names them says what replaced them.
    REPLACED_KEYS = {"constant": _FORCE_KEYS, "gust_std": _FORCE_KEYS,
                     "gust_bandwidth_hz": _FORCE_KEYS}

    @property
    def mean_speed(self) -> float:
        return float(math.hypot(*self.mean))


@dataclasses.dataclass
class AeroConfig:
    """Drag of the simulated vehicle from its airspeed. Rotor drag after Martin & Salaun (2010),
    as in PX4's Gazebo motor model: each rotor -c omega v_perp, v_perp the airspeed in the rotor
    plane, omega = sqrt(thrust / rotors.thrust_coefficient). Body drag quadratic in the body
    axes: -k_i |v| v_i."""
    rotor_drag_coefficient: float = field(8.06428e-5, min=0.0, doc="c, N per (rad/s * m/s): "
                                          "PX4's Gazebo iris (rotorDragCoefficient)")
    body_drag: list[float] = field(default_factory=_vec(0.012, 0.012, 0.03), length=3, min=0.0,
                                   doc="k per body axis, N/(m/s)^2: 0.5 rho C_D A with rho = "
                                       "1.225, C_D = 1, A = 0.02 m^2 (side), 0.05 m^2 (top)")
