"""The `sensors.imu.vibration` section: rotor vibration in the simulated IMU's samples, after
its anti-alias filter, aliased by its sampling (the model and its calibration to EuRoC V1_01:
vehicle/imu_vibration.py)."""

import dataclasses

from vioquad_drake.config.loader import field, list_default as _vec


@dataclasses.dataclass
class ImuVibrationConfig:
    """Per rotor, harmonics 1 (imbalance), 2 (blade pass, 2 blades) and 4 of its speed
    sqrt(thrust / k_T), amplitude proportional to thrust / hover thrust, zero with the rotors
    stopped."""
    enabled: bool = field(False, doc="rotor vibration on the IMU's accelerometer and gyro")
    accel_amplitude: list[float] = field(
        default_factory=_vec(1.3, 3.2, 6.4), length=3, min=0.0,
        doc="peak specific force of one rotor's harmonic 1, 2, 4 at hover thrust before the "
            "anti-alias filter (times the axis weight), m/s^2")
    gyro_amplitude: list[float] = field(
        default_factory=_vec(0.09, 0.24, 0.5), length=3, min=0.0,
        doc="the same for the gyro, rad/s")
    accel_axis_weights: list[float] = field(
        default_factory=_vec(1.0, 0.6, 1.0), length=3, min=0.0,
        doc="scale of the accelerometer's vibration per body axis (x, y, z)")
    gyro_axis_weights: list[float] = field(
        default_factory=_vec(0.7, 1.0, 0.7), length=3, min=0.0,
        doc="scale of the gyro's vibration per body axis")
    cutoff_hz: float = field(80.0, min=1.0, max=2000.0,
                             doc="the IMU's anti-alias low-pass (Butterworth) cutoff, Hz")
    filter_order: int = field(2, min=1, max=8, doc="order of the anti-alias Butterworth")
    internal_rate_hz: float = field(0.0, min=0.0, max=100000.0,
                                    doc="0: analogue anti-alias filter; > 0: digital "
                                        "(bilinear) at this internal sample rate, Hz")
    speed_spread: float = field(0.02, min=0.0, max=0.2,
                                doc="rotor-to-rotor speed spread at equal thrust (propeller "
                                    "tolerances): the four rotors' lines beat instead of "
                                    "adding with fixed phases")

    def validate(self, key: str = "sensors.imu.vibration"):
        if 0.0 < self.internal_rate_hz <= 2.0 * self.cutoff_hz:
            raise ValueError(f"key '{key}.internal_rate_hz': expected 0 or above twice "
                             f"cutoff_hz ({2.0 * self.cutoff_hz}), got {self.internal_rate_hz}")
