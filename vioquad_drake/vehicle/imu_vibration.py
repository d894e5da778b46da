"""Rotor vibration in the IMU's samples, as a real MEMS IMU reports it: filtered and aliased.

The physics. Rotor i turns at omega_i = sqrt(T_i / k_T) (thrust T_i, the vehicle's thrust
coefficient k_T); at hover (m g / 4 per rotor) that is ~126 Hz for the project's 1.5 kg
quadrotor, its blade pass (2 blades) ~253 Hz, the blade pass's harmonic ~505 Hz. Each harmonic
h in HARMONICS (1: imbalance, 2: blade pass, 4: its harmonic) shakes the body with a force
proportional to omega_i^2, i.e. to T_i / T_hover, along a fixed direction d_{i,h}:
    v(t) = sum_{i,h} A_h (T_i / T_hover) d_{i,h} sin(h theta_i(t) + phi_{i,h}),
theta_i the rotor's angle. All of these lie above the 200 Hz IMU's Nyquist frequency. A MEMS
IMU samples internally fast, low-passes (here a Butterworth of `filter_order` at `cutoff_hz`)
and decimates; what passes the filter folds to |f - round(f / rate) rate|: 126 Hz -> 74 Hz,
253 -> 53 Hz, 505 -> 95 Hz at 200 Hz.

Why the model is exact. A linear filter's steady-state answer to sin(w t + phi) is
|H(jw)| sin(w t + phi + arg H(jw)); sampling that continuous output at t_k IS the decimation
and the aliasing, so no fast internal signal has to be simulated. For a slowly varying speed
the same holds with the phase integrated (theta_i from omega_i, trapezoid between samples, exact
for a linear speed ramp): aliasing is a phase effect, so the phase must be right, while |H| and
arg H may follow the instantaneous frequency. With `internal_rate_hz` > 0 the filter is the
digital one at that rate (bilinear, prewarped at the cutoff, as scipy.signal.butter), whose
response at f is the analogue one at tan(pi f / fs) / tan(pi fc / fs) (this also folds lines
above fs / 2 correctly); 0 is the analogue limit.

Directions and phases are fixed (not drawn): d_{i,h} are the four diagonals of a cube, one per
rotor, so over the four rotors every body axis gets the same share (sum_i d_{i,h,a}^2 = 4/3),
scaled per axis by `*_axis_weights`; phi_{i,h} follow the golden ratio. Equal thrusts would
make the four rotors' lines add with fixed phases (a std set by phi, not by A); real rotors
differ by a few percent in speed at equal thrust (propeller tolerances), so rotor i runs at
(1 + speed_spread c_i) sqrt(T_i / k_T), c = -1, -1/3, 1/3, 1: the lines beat, and the
per-axis variance over a few seconds is the incoherent sum (`hover_std`):
    std_a^2 ~ (2/3) w_a^2 sum_h (A_h |H(h f_hover)|)^2.

Calibration (EuRoC V1_01, ADIS16448 at 200 Hz, on the ground with rotors running 1.5-4.5 s,
then in flight). Per-axis std in 0.5 s blocks: accel 0.11-1.29 (vertical), 0.15-0.39,
0.07-1.27 m/s^2; gyro 0.005-0.06 rad/s; in flight accel ~1.2, 0.45, 0.9. Its spectrum is a
single line sweeping 23 -> 40 -> 55 -> 70 -> 79 Hz as the rotors spin up on the ground and
sitting at 92-99 Hz in flight (rotors near 100 Hz, at or folded about Nyquist): 55-80 % of the
variance of the vertical and one horizontal axis lies within 6 Hz of it, 70-97 % above 40 Hz;
the other horizontal axis is weaker. Lines, not broadband, so no broadband part is modelled.
The defaults (80 Hz 2nd-order filter; accel A = 1.3, 3.2, 6.4 m/s^2 with axis weights
1, 0.6, 1; gyro A = 0.09, 0.24, 0.5 rad/s with weights 0.7, 1, 0.7) give at hover
std = 0.49, 0.29, 0.49 m/s^2 and 0.025, 0.035, 0.025 rad/s: the middle of the real data's
ground-phase range, its strong-strong-weak axis pattern (body z is the real IMU's vertical x),
with the imbalance line carrying ~65 % of the variance as the real data's line does.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

HARMONICS = np.array([1.0, 2.0, 4.0])   # imbalance, blade pass (2 blades), its harmonic
NUM_ROTORS = 4
_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0
# The cube's diagonals: each axis component is +-1/sqrt(3), so each axis gets 1/3 per rotor.
_DIAGONALS = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]]) / math.sqrt(3.0)


def butterworth_poles(order: int) -> np.ndarray:
    """The poles of the analogue Butterworth low-pass of cutoff 1 rad/s (left half-plane)."""
    k = np.arange(1, order + 1)
    return np.exp(1j * math.pi * (2 * k + order - 1) / (2 * order))


def antialias_response(f_hz, cutoff_hz: float, order: int, internal_rate_hz: float = 0.0,
                       poles=None) -> np.ndarray:
    """The Butterworth low-pass's complex frequency response H at `f_hz` (array): analogue
    (internal_rate_hz 0) or digital at that rate (bilinear with prewarping, scipy's butter).
    H(s) = 1 / prod_k (s / w_c - p_k); prod_k (-p_k) = 1, so H(0) = 1."""
    poles = butterworth_poles(order) if poles is None else poles
    f = np.asarray(f_hz, dtype=float)
    if internal_rate_hz > 0.0:
        x = np.tan(math.pi * f / internal_rate_hz) / math.tan(math.pi * cutoff_hz / internal_rate_hz)
    else:
        x = f / cutoff_hz
    return 1.0 / np.prod(1j * x[..., None] - poles, axis=-1)


def speed_factors(spread: float) -> np.ndarray:
    """Each rotor's speed relative to sqrt(T / k_T): 1 + spread * (-1, -1/3, 1/3, 1)."""
    return 1.0 + spread * np.linspace(-1.0, 1.0, NUM_ROTORS)


def rotor_speeds(thrusts, thrust_coefficient: float, factors=1.0) -> np.ndarray:
    """Rotor speeds, rad/s, from thrusts, N (a negative thrust is a stopped rotor)."""
    return factors * np.sqrt(np.maximum(np.asarray(thrusts, dtype=float), 0.0)
                             / thrust_coefficient)


def advance_phases(theta, omega_prev, omega, dt: float) -> np.ndarray:
    """Rotor angles after dt: the trapezoid on the speed (exact for a linear ramp), kept in
    [0, 2 pi) so that h theta stays precise over a long flight (h is an integer)."""
    return np.mod(theta + 0.5 * dt * (np.asarray(omega_prev) + np.asarray(omega)), 2.0 * math.pi)


def direction_table(accel_amplitude, gyro_amplitude, accel_axis_weights,
                    gyro_axis_weights) -> np.ndarray:
    """(NUM_ROTORS * len(HARMONICS), 6): row (i, h) is A_h w * d_{i,h} for [accel, gyro] at
    hover thrust. Rotor i's harmonic j takes diagonal (i + j) mod 4 for the accelerometer and
    (i + 2 j + 1) mod 4 for the gyro, so rotors and harmonics shake along different axes."""
    rows = []
    for i in range(NUM_ROTORS):
        for j in range(len(HARMONICS)):
            accel = accel_amplitude[j] * np.asarray(accel_axis_weights) * _DIAGONALS[(i + j) % 4]
            gyro = gyro_amplitude[j] * np.asarray(gyro_axis_weights) * _DIAGONALS[(i + 2 * j + 1) % 4]
            rows.append(np.concatenate([accel, gyro]))
    return np.array(rows)


def phase_offsets() -> np.ndarray:
    """phi_{i,h} (NUM_ROTORS, len(HARMONICS)): the golden-ratio sequence, fixed."""
    n = np.arange(1, NUM_ROTORS * len(HARMONICS) + 1)
    return (2.0 * math.pi * np.mod(n * _GOLDEN, 1.0)).reshape(NUM_ROTORS, len(HARMONICS))


def denominator_parts(order: int) -> tuple:
    """Real polynomials (coefficient tuples, highest power first) of Re and Im of the
    Butterworth's denominator D(j x) = prod_k (j x - p_k), x the normalised frequency: the hot
    path stays in real arithmetic (H = 1 / D)."""
    c = np.poly(butterworth_poles(order)).real[::-1]       # D(s) = sum_m c_m s^m
    unit = 1j ** np.arange(len(c))                          # (j x)^m = j^m x^m
    return (tuple(float(v) for v in (c * unit.real)[::-1]),
            tuple(float(v) for v in (c * unit.imag)[::-1]))


def _horner(coefficients, x):
    """np.polyval without its checks (a fifth of its cost on a (4, 3) array)."""
    y = coefficients[0] * x
    for c in coefficients[1:-1]:
        y = (y + c) * x
    return y + coefficients[-1]


class VibrationModel(NamedTuple):
    """The constants of one IMU's vibration, built once (`vibration_model`)."""
    table: np.ndarray          # (12, 6), direction_table
    phases: np.ndarray         # (4, 3), phase_offsets
    factors: np.ndarray        # (4,), speed_factors
    re_denominator: tuple          # denominator_parts
    im_denominator: tuple
    frequency_scale: np.ndarray    # (3,): omega -> x (analogue) or tan's argument (digital)
    tan_scale: float               # digital: 1 / tan(pi fc / fs); 0: analogue
    thrust_coefficient: float
    hover_thrust: float        # N per rotor: the amplitudes' reference


def vibration_model(config, thrust_coefficient: float, hover_thrust: float) -> VibrationModel:
    """The model of an `ImuVibrationConfig` on a vehicle of thrust coefficient k_T, N/(rad/s)^2,
    and hover thrust per rotor, N."""
    fs, fc = float(config.internal_rate_hz), float(config.cutoff_hz)
    if fs > 0.0:      # x = tan(pi h f / fs) / tan(pi fc / fs), f = omega / (2 pi)
        scale, tan_scale = HARMONICS / (2.0 * fs), 1.0 / math.tan(math.pi * fc / fs)
    else:             # x = h f / fc
        scale, tan_scale = HARMONICS / (2.0 * math.pi * fc), 0.0
    return VibrationModel(
        direction_table(config.accel_amplitude, config.gyro_amplitude,
                        config.accel_axis_weights, config.gyro_axis_weights),
        phase_offsets(), speed_factors(config.speed_spread),
        *denominator_parts(config.filter_order), scale, tan_scale,
        float(thrust_coefficient), float(hover_thrust))


def vibration_sample(model: VibrationModel, theta, omega, thrusts) -> np.ndarray:
    """The filtered vibration [accel (3), gyro (3)] at the sample time, rotor angles `theta`
    and speeds `omega` (4 each, rad and rad/s), thrusts (4, N). Zero thrust: zero."""
    ratio = np.maximum(thrusts, 0.0) / model.hover_thrust
    x = np.asarray(omega)[:, None] * model.frequency_scale                # (4, 3)
    if model.tan_scale:
        x = np.tan(x) * model.tan_scale
    re, im = _horner(model.re_denominator, x), _horner(model.im_denominator, x)
    psi = np.asarray(theta)[:, None] * HARMONICS + model.phases
    # Im(e^{j psi} / D) = |H| sin(psi + arg H), H = 1 / D: the filter's steady state.
    s = ratio[:, None] * (np.sin(psi) * re - np.cos(psi) * im) / (re * re + im * im)
    return s.reshape(-1) @ model.table


def hover_std(config, hover_speed: float) -> np.ndarray:
    """The per-axis std [accel (3), gyro (3)] of the vibration at hover thrust on all rotors
    (`hover_speed`, rad/s, of a rotor at it), over a window long enough for the rotors' lines
    to beat (speed_spread > 0): the incoherent sum, (2/3) w_a^2 sum_h (A_h |H(h f_i)|)^2
    averaged over the rotors' slightly different speeds."""
    f = np.outer(hover_speed * speed_factors(config.speed_spread), HARMONICS) / (2 * math.pi)
    gain2 = np.abs(antialias_response(f, config.cutoff_hz, config.filter_order,
                                      config.internal_rate_hz)) ** 2          # (4, 3)
    out = []
    for amplitude, weights in ((config.accel_amplitude, config.accel_axis_weights),
                               (config.gyro_amplitude, config.gyro_axis_weights)):
        per_rotor = gain2 @ np.asarray(amplitude, dtype=float) ** 2        # (4,)
        out.append(np.asarray(weights) * math.sqrt(0.5 * per_rotor.sum() / 3.0))
    return np.concatenate(out)
