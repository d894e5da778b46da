"""A linear Kalman filter of height for the fallback: x = [z, v_z, b_baro, b_acc], z the height
of the body origin in W (z up, origin on the ground below take-off).

    predict:  a = (R_WB f_B)_z - g - b_acc    (R_WB from the Mahony filter)
              z += v_z dt + a dt^2 / 2,  v_z += a dt,  biases random walks
    baro:     y = z + b_baro                    (altitude with its slow drift)
    range:    y = range cos(tilt) + range_offset = z - surface    (range along body -z)

Why the accelerometer-bias state: a vertical accelerometer error b (bias walk, a bias step
fault, the attitude's g (1 - cos e) error) makes a filter without it settle at a velocity error
of about b times its velocity time constant (several seconds with a 0.1 m noisy baro): 0.1 m/s
for b = 0.03 m/s^2, half the fallback's 0.2 m/s descent. With it the error goes to zero; b_acc
is observable from the baro alone (it doubly integrates, b_baro does not).

b_baro is observable only at rest with a known height (initialisation) and while the
rangefinder sees the ground; otherwise z drifts with the baro (nothing can tell them apart).
`surface` is the height of whatever the rangefinder sees (0: the ground); a pad top or a
raised pad makes a step in the range at its edge: the chi-square gate rejects it, and when the
range keeps being rejected for `surface_reset_s` while the baro agrees with z, the surface is
re-anchored at z - range cos(tilt) (the range then measures height above the new surface);
without a baro the range is then fused ungated (the IMU-only z is what drifted).

Gates: each update with normalised innovation nu^2 / S above `gate` (chi-square, 1 dof) is
rejected: baro spikes, range steps. After `reset_s` of consecutive baro rejections the filter
is the one that is wrong (or the baro stepped): the baro is then fused ungated once.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from vioquad_drake.core.port_types import GRAVITY

Z, VZ, BARO_BIAS, ACC_BIAS = range(4)
FRESH_AFTER_SUSPENSION_S = 0.5   # leaving ground effect: valid for this long without a baro


@dataclasses.dataclass(frozen=True)
class VerticalParams:
    # Process noise (continuous densities): the vertical acceleration from the IMU carries
    # the attitude error times the horizontal specific force and vibration, far above the
    # accelerometer's own white noise (2e-3 m/s^2/sqrt(Hz)).
    accel_noise: float = 0.02         # m/s^2/sqrt(Hz)
    accel_bias_walk: float = 0.01     # m/s^3/sqrt(Hz)
    baro_bias_walk: float = 0.02      # m/s/sqrt(Hz): baro drift, ~0.1 m per minute
    baro_sigma: float = 0.1           # m per sample (MS5611); raised to the spread at rest
    range_sigma: float = 0.02         # m per sample at zero range (TFmini-S: 0.02 + 0.01 r)
    range_sigma_per_metre: float = 0.01
    range_min: float = 0.1            # m
    # Rotor wash reads the baro low close to the surface (PX4's EKF2_GND_MAX_HGT): below this
    # height over the surface the baro is not fused, the IMU carries z for the last 0.5 m
    # (2.5 s at 0.2 m/s: a 0.01 m/s^2 residual accelerometer bias makes 0.025 m/s), for at
    # most ground_effect_max_s (then the estimate is no longer called valid). 0: off.
    ground_effect_height: float = 0.5  # m
    ground_effect_max_s: float = 10.0
    range_max: float = 8.0            # m
    max_range_tilt: float = 0.35      # rad (20 deg): beyond, the ray's footprint is not below
    gate: float = 9.0                 # chi-square, 1 dof (3 sigma)
    reset_s: float = 1.0              # consecutive baro rejections before an ungated update
    surface_reset_s: float = 0.5      # consecutive range rejections before re-anchoring
    ground_snap: float = 0.08         # m: a re-anchored surface this close to 0 is the ground
    max_range_offset: float = 0.3     # m: a larger range offset at rest is not calibrated
    # Initial uncertainty at rest (the height is known, the biases nearly so).
    z0_sigma: float = 0.01
    v0_sigma: float = 0.01
    acc_bias0_sigma: float = 0.01     # |f| - g over the rest window: the vertical bias


def vertical_initial(z0: float, baro_mean=None, accel_bias: float = 0.0,
                     params: VerticalParams = VerticalParams(), baro_count: int = 1):
    """(x, P) at rest at the known height z0: the baro bias is the mean baro minus z0."""
    p = params
    b = 0.0 if baro_mean is None else float(baro_mean) - z0
    x = np.array([z0, 0.0, b, accel_bias])
    baro_bias_sigma = p.baro_sigma / math.sqrt(max(baro_count, 1)) + 0.02
    P = np.diag([p.z0_sigma ** 2, p.v0_sigma ** 2,
                 (baro_bias_sigma if baro_mean is not None else 10.0) ** 2,
                 p.acc_bias0_sigma ** 2])
    return x, P


def vertical_acceleration(R_WB, f_B) -> float:
    """(R_WB f_B)_z - g: the vertical acceleration the IMU measures (before its bias)."""
    return float(np.asarray(R_WB)[2, :] @ np.asarray(f_B, dtype=float)) - GRAVITY


def vertical_predict(x, P, accel_z: float, dt: float, params: VerticalParams = VerticalParams()):
    """Propagate over dt with the measured vertical acceleration accel_z (bias not removed)."""
    p = params
    F = np.array([[1.0, dt, 0.0, -0.5 * dt * dt],
                  [0.0, 1.0, 0.0, -dt],
                  [0.0, 0.0, 1.0, 0.0],
                  [0.0, 0.0, 0.0, 1.0]])
    G = np.array([0.5 * dt * dt, dt, 0.0, 0.0])
    x = F @ x + G * accel_z
    qa = p.accel_noise ** 2
    Q = np.zeros((4, 4))
    Q[:2, :2] = qa * np.array([[dt ** 3 / 3, dt ** 2 / 2], [dt ** 2 / 2, dt]])
    Q[BARO_BIAS, BARO_BIAS] = p.baro_bias_walk ** 2 * dt
    Q[ACC_BIAS, ACC_BIAS] = p.accel_bias_walk ** 2 * dt
    return x, F @ P @ F.T + Q


def scalar_update(x, P, y: float, H, offset: float, sigma: float, gate: float | None):
    """Kalman update with y = H x + offset + noise(sigma). Returns (x, P, accepted, nis);
    gate None: no gate. Joseph form: P stays symmetric positive over thousands of updates."""
    H = np.asarray(H, dtype=float)
    innovation = float(y - H @ x - offset)
    S = float(H @ P @ H + sigma * sigma)
    nis = innovation * innovation / S
    if not np.isfinite(nis) or (gate is not None and nis > gate):
        return x, P, False, nis
    K = P @ H / S
    x = x + K * innovation
    A = np.eye(len(x)) - np.outer(K, H)
    P = A @ P @ A.T + np.outer(K, K) * sigma * sigma
    return x, 0.5 * (P + P.T), True, nis


BARO_H = np.array([1.0, 0.0, 1.0, 0.0])
RANGE_H = np.array([1.0, 0.0, 0.0, 0.0])


def baro_update(x, P, altitude: float, sigma: float, gated: bool = True,
                params: VerticalParams = VerticalParams()):
    return scalar_update(x, P, altitude, BARO_H, 0.0, sigma, params.gate if gated else None)


def range_height(range_m: float, R_WB, range_offset: float = 0.0,
                 params: VerticalParams = VerticalParams()):
    """Height of the body origin above the surface below from a range along body -z, or None
    where the range is out of its interval or the body too tilted (footprint not below)."""
    cos_tilt = float(np.asarray(R_WB)[2, 2])
    if not (np.isfinite(range_m) and params.range_min <= range_m <= params.range_max):
        return None
    if cos_tilt < math.cos(params.max_range_tilt):
        return None
    return range_m * cos_tilt + range_offset


def range_update(x, P, height: float, surface: float, sigma: float,
                 params: VerticalParams = VerticalParams()):
    """Fuse a height above the surface: y = z - surface."""
    return scalar_update(x, P, height, RANGE_H, -surface, sigma, params.gate)


@dataclasses.dataclass
class VerticalMemory:
    """The filter with its bookkeeping (times in the filter's own clock `t`)."""
    x: np.ndarray
    P: np.ndarray
    baro_sigma: float
    range_sigma: float = VerticalParams.range_sigma
    surface: float = 0.0              # height in W of what the rangefinder sees
    range_offset: float = 0.0         # calibrated at rest: mount below the origin, ground
    t: float = 0.0
    t_baro: float = -math.inf         # newest accepted baro / range
    t_range: float = -math.inf
    baro_rejected_since: float = math.nan   # first of the current run of rejections
    range_rejected_since: float = math.nan
    range_rejected_sum: float = 0.0   # sum and count of z - height over the run of rejections
    range_rejected_n: int = 0
    baro_rejects: int = 0
    range_rejects: int = 0
    surface_resets: int = 0
    ground_effect_since: float = math.nan   # baro suspended near the surface since


def vertical_start(z0: float, baro_samples=None, range_samples=None, cos_tilt: float = 1.0,
                   accel_bias: float = 0.0, params: VerticalParams = VerticalParams()):
    """The filter at rest at the known height z0 (W's ground is 0) from the baro and range
    samples of the rest window (either may be empty or None)."""
    p = params
    baro = np.asarray([] if baro_samples is None else baro_samples, dtype=float)
    baro = baro[np.isfinite(baro)]
    sigma = max(p.baro_sigma, float(baro.std()) if len(baro) > 2 else 0.0)
    x, P = vertical_initial(z0, baro.mean() if len(baro) else None, accel_bias,
                            dataclasses.replace(p, baro_sigma=sigma), max(len(baro), 1))
    ranges = np.asarray([] if range_samples is None else range_samples, dtype=float)
    ranges = ranges[np.isfinite(ranges)]
    range_sigma = max(p.range_sigma, float(ranges.std()) - p.range_sigma_per_metre * z0
                      if len(ranges) > 2 else 0.0)
    mem = VerticalMemory(x=x, P=P, baro_sigma=sigma, range_sigma=range_sigma)
    if len(baro):
        mem.t_baro = 0.0                    # the rest window's baro is fused in the bias
    if len(ranges):
        mem.t_range = 0.0
        offset = z0 - float(np.median(ranges)) * cos_tilt
        if abs(offset) <= p.max_range_offset:
            mem.range_offset = offset       # the sensor's mount: range 0 is not the origin
        else:
            mem.surface = offset            # standing on something raised by that much
    return mem


def vertical_step(mem: VerticalMemory, dt: float, accel_z: float, R_WB, baro=None,
                  range_m=None, params: VerticalParams = VerticalParams()) -> VerticalMemory:
    """Predict over dt, then fuse a new baro altitude and a new range (None: no new sample).
    Returns a new memory (the argument is not modified)."""
    p = params
    previous, mem = mem, dataclasses.replace(mem)
    if np.isfinite(accel_z) and dt > 0:
        mem.x, mem.P = vertical_predict(mem.x, mem.P, accel_z, dt, p)
        mem.t += dt
    in_ground_effect = mem.x[Z] - mem.surface < p.ground_effect_height
    if not in_ground_effect:
        if np.isfinite(mem.ground_effect_since):     # valid up to here: no gap in `valid`
            mem.t_baro = max(mem.t_baro, mem.t - FRESH_AFTER_SUSPENSION_S)
        mem.ground_effect_since = math.nan
    elif baro is not None and not np.isfinite(mem.ground_effect_since):
        mem.ground_effect_since = mem.t
    if baro is not None and np.isfinite(baro) and not in_ground_effect:
        stale = (np.isfinite(mem.baro_rejected_since)
                 and mem.t - mem.baro_rejected_since >= p.reset_s)
        x, P, accepted, _ = baro_update(mem.x, mem.P, baro, mem.baro_sigma, not stale, p)
        if accepted:
            mem.x, mem.P, mem.t_baro, mem.baro_rejected_since = x, P, mem.t, math.nan
        else:
            mem.baro_rejects += 1
            if not np.isfinite(mem.baro_rejected_since):
                mem.baro_rejected_since = mem.t
    height = None if range_m is None else range_height(range_m, R_WB, mem.range_offset, p)
    if height is not None:
        sigma = mem.range_sigma + p.range_sigma_per_metre * range_m
        x, P, accepted, _ = range_update(mem.x, mem.P, height, mem.surface, sigma, p)
        if accepted:
            mem.x, mem.P, mem.t_range, mem.range_rejected_since = x, P, mem.t, math.nan
            mem.range_rejected_sum, mem.range_rejected_n = 0.0, 0
        else:
            mem.range_rejects += 1
            if not np.isfinite(mem.range_rejected_since):
                mem.range_rejected_since = mem.t
                mem.range_rejected_sum, mem.range_rejected_n = 0.0, 0
            mem.range_rejected_sum += float(mem.x[Z] - height)
            mem.range_rejected_n += 1
            if mem.t - mem.range_rejected_since >= p.surface_reset_s:
                if mem.t - mem.t_baro <= p.surface_reset_s:
                    # Consistently off while the baro agrees with z: the surface below changed
                    # (its height: the mean over the run, not one noisy sample).
                    surface = mem.range_rejected_sum / mem.range_rejected_n
                    # Back over the ground, whose height is known (W's z = 0 is on it).
                    mem.surface = 0.0 if abs(surface) < p.ground_snap else surface
                    mem.surface_resets += 1
                else:
                    # Nothing else holds z (no baro): the IMU's z drifted, the range is right.
                    mem.x, mem.P, _, _ = scalar_update(mem.x, mem.P, height, RANGE_H,
                                                       -mem.surface, sigma, None)
                    mem.t_range = mem.t
                mem.range_rejected_since = math.nan
    if not (np.all(np.isfinite(mem.x)) and np.all(np.isfinite(mem.P))):
        return dataclasses.replace(previous, t=mem.t)     # never NaN: hold the last good one
    return mem


def vertical_valid(mem: VerticalMemory, max_age: float = 1.0,
                   params: VerticalParams = VerticalParams()) -> bool:
    """A height sensor was fused within max_age (or the baro is suspended in ground effect, for
    a while): the estimate is more than dead reckoning."""
    suspended = (np.isfinite(mem.ground_effect_since)
                 and mem.t - mem.ground_effect_since <= params.ground_effect_max_s)
    return bool(suspended or min(mem.t - mem.t_baro, mem.t - mem.t_range) <= max_age)
