"""The vertical Kalman filter against a descent of known z(t): the accelerometer reads the
exact vertical acceleration + g with a bias and white noise, the baro z + a drifting offset +
noise at 50 Hz (BarometerConfig's MS5611 numbers), the rangefinder z + noise (a + b range) at
20 Hz (TFmini-S numbers)."""

import math

import numpy as np
import pytest

from vioquad_drake.core.port_types import GRAVITY
from vioquad_drake.estimation.fallback.vertical_filter import (VerticalParams, range_height,
                                                               vertical_acceleration,
                                                               vertical_start, vertical_step,
                                                               vertical_valid)

DT = 0.005
ACCEL_STD = 2.0e-3 * math.sqrt(200.0)
Z0 = 0.12           # rest height on the ground
TOP = 3.0


def profile(t):
    """(z, v_z, a_z): 2 s at rest, a climb to 3 m in 6 s, 2 s hover, a descent to the ground in
    15 s (cosine blends: peak 0.86 then 0.30 m/s), then rest."""
    def blend(s, T, z_a, z_b):
        w = math.pi / T
        return (z_a + (z_b - z_a) * (1 - math.cos(w * s)) / 2, (z_b - z_a) * w * math.sin(w * s) / 2,
                (z_b - z_a) * w * w * math.cos(w * s) / 2)
    if t < 2.0:
        return Z0, 0.0, 0.0
    if t < 8.0:
        return blend(t - 2.0, 6.0, Z0, TOP)
    if t < 10.0:
        return TOP, 0.0, 0.0
    if t < 25.0:
        return blend(t - 10.0, 15.0, TOP, Z0)
    return Z0, 0.0, 0.0


def fly(with_baro=True, with_range=True, seed=0, accel_bias=0.04, baro_offset=0.7,
        baro_spike_at=None, range_step=None, t_end=25.0, params=VerticalParams()):
    """Run the filter through the profile; returns the log (t, z error, v error, valid) and the
    memory. `range_step`: (t0, t1, height) a raised surface seen by the rangefinder."""
    rng = np.random.default_rng(seed)
    rest = int(0.5 / DT)
    baro_rest = Z0 + baro_offset + 0.1 * rng.standard_normal(rest // 4) if with_baro else None
    range_rest = Z0 + 0.02 * rng.standard_normal(rest // 10) if with_range else None
    # At rest |f| - g is the accelerometer's vertical bias (measured, as the estimator does).
    mem = vertical_start(Z0, baro_rest, range_rest, 1.0, accel_bias, params)
    drift, log = 0.0, []
    for k in range(int(round(t_end / DT))):
        t = (k + 1) * DT
        z, v, a = profile(t)
        f_B = np.array([0.0, 0.0, a + GRAVITY + accel_bias + ACCEL_STD * rng.standard_normal()])
        baro = rng_m = None
        if with_baro and k % 4 == 0:
            drift += 0.02 * math.sqrt(4 * DT) * rng.standard_normal()
            baro = z + baro_offset + drift + 0.1 * rng.standard_normal()
            if baro_spike_at is not None and abs(t - baro_spike_at) < 2 * DT:
                baro += 5.0
        if with_range and k % 10 == 0:
            surface = range_step[2] if range_step and range_step[0] <= t < range_step[1] else 0.0
            r = z - surface
            if r > 0.1:
                rng_m = r + (0.02 + 0.01 * r) * rng.standard_normal()
        mem = vertical_step(mem, DT, vertical_acceleration(np.eye(3), f_B), np.eye(3), baro,
                            rng_m, params)
        log.append((t, mem.x[0] - z, mem.x[1] - v, vertical_valid(mem, 1.0, params)))
    return np.array(log), mem


def test_descent_with_baro_and_rangefinder():
    log, mem = fly()
    t, ez, ev = log[:, 0], log[:, 1], log[:, 2]
    flying = t > 2.0
    assert np.sqrt(np.mean(ev[flying] ** 2)) < 0.03
    assert np.max(np.abs(ev[flying])) < 0.08
    assert np.max(np.abs(ez[flying])) < 0.08
    assert np.all(log[:, 3])
    # The last metre of the descent (what the touchdown sees): z within 3 cm, v_z within 5 cm/s.
    low = (t > 19.0) & (t < 25.0)
    assert np.max(np.abs(ez[low])) < 0.03 and np.max(np.abs(ev[low])) < 0.05
    assert mem.surface_resets == 0


def test_baro_only_tracks_vertical_speed_and_drifts_with_the_baro():
    log, mem = fly(with_range=False)
    t, ez, ev = log[:, 0], log[:, 1], log[:, 2]
    assert np.sqrt(np.mean(ev[t > 2.0] ** 2)) < 0.04
    assert np.max(np.abs(ev[t > 2.0])) < 0.12
    # z only as good as the baro's drift (0.02 m/sqrt(s): ~0.1 m over 25 s) and its noise.
    assert np.max(np.abs(ez)) < 0.35
    assert np.all(log[:, 3])
    # The baro offset is estimated at rest from the known height, the accel bias in flight.
    assert mem.x[3] == pytest.approx(0.04, abs=0.02)


def test_a_baro_spike_is_rejected():
    base, _ = fly(with_range=False, seed=1)
    log, mem = fly(with_range=False, seed=1, baro_spike_at=12.0)
    assert mem.baro_rejects >= 1
    # The +5 m spike moves z by less than 1 cm (the same noise draws without it).
    assert np.max(np.abs(log[:, 1] - base[:, 1])) < 0.01


def test_a_range_step_at_a_raised_surface_is_gated_and_reanchored():
    # From 12 s to 16 s the vehicle (2.9 -> 2.2 m) passes over a 0.3 m raised pad.
    log, mem = fly(range_step=(12.0, 16.0, 0.3))
    t, ez = log[:, 0], log[:, 1]
    assert mem.surface_resets >= 2          # onto the pad and back to the ground
    assert mem.surface == 0.0                # back on the ground, snapped to it
    assert np.max(np.abs(ez)) < 0.08        # the 0.3 m step never reaches z
    assert np.max(np.abs(ez[t > 20.0])) < 0.04


def test_rangefinder_geometry_and_limits():
    tilt = 0.2
    R = np.array([[1, 0, 0], [0, math.cos(tilt), -math.sin(tilt)], [0, math.sin(tilt), math.cos(tilt)]])
    assert range_height(2.0, R) == pytest.approx(2.0 * math.cos(tilt))
    assert range_height(2.0, R, range_offset=0.05) == pytest.approx(2.0 * math.cos(tilt) + 0.05)
    R_steep = np.array([[1, 0, 0], [0, 0.8, -0.6], [0, 0.6, 0.8]])   # 37 deg
    assert range_height(2.0, R_steep) is None
    assert range_height(0.05, np.eye(3)) is None and range_height(np.nan, np.eye(3)) is None


def test_rest_calibration_of_the_rangefinder_mount_and_the_baro_offset():
    mem = vertical_start(0.12, [10.5, 10.7, 10.6], [0.07, 0.07, 0.07])
    assert mem.x[2] == pytest.approx(10.6 - 0.12)
    assert mem.range_offset == pytest.approx(0.05)       # the sensor sits 5 cm above the ground...
    assert mem.surface == 0.0
    mem = vertical_start(0.62, None, [0.12])              # ...or the vehicle stands on a 0.5 m box
    assert mem.surface == pytest.approx(0.5) and mem.range_offset == 0.0
