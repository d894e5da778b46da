"""The thrust map (5.1, Figure 5.3): its inverse, and tools/fit_thrust_map.py recovering known
coefficients from synthetic PX4 ULogs and a MAVLink tlog of a simulated flight."""

import os
import struct

import numpy as np
import pytest
import yaml

from vioquad_drake._data.tools import fit_thrust_map
from vioquad_drake.core.port_types import GRAVITY
from vioquad_drake.hardware.thrust_map import ThrustMap

from tests.ulog_synthetic import write_ulog

TRUE_MAP = np.array([0.02, 0.045, -0.0009, 0.00003])   # increasing on [0, 40]
RATE = 200.0


def true_thrust(tau):
    return np.polynomial.polynomial.polyval(tau, TRUE_MAP)


def synthetic_flight(seed=0, duration=60.0, ground=3.0, lag=0.03, noise=0.4):
    """200 Hz: commanded tau, PX4 thrust through TRUE_MAP, the motors' first-order lag, noisy
    specific force in FRD, a tilting attitude; idle on the ground before and after."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration + 2 * ground, 1.0 / RATE)
    s = t - ground
    tau_cmd = (GRAVITY + 3.0 * np.sin(0.7 * s) + 2.0 * np.sin(2.3 * s + 1.0)
               + 0.8 * np.sin(5.1 * s))
    airborne = (s >= 0) & (s <= duration)
    thrust = np.where(airborne, true_thrust(tau_cmd), 0.0)
    a = np.exp(-1.0 / (RATE * lag)) if lag > 0 else 0.0
    tau = np.empty_like(tau_cmd)
    tau[0] = 0.0
    for i in range(1, len(t)):
        tau[i] = a * tau[i - 1] + (1 - a) * (tau_cmd[i - 1] if airborne[i - 1] else 0.0)
    tau = np.where(airborne | (tau > 0.5), tau, 0.0)
    specific_force = np.column_stack([rng.normal(0, 0.3, len(t)), rng.normal(0, 0.3, len(t)),
                                      -tau + rng.normal(0, noise, len(t)) if noise else -tau])
    grounded = ~airborne & (tau < 0.5)
    specific_force[grounded] = [0.0, 0.0, -GRAVITY]          # resting: the ground holds it up
    roll, pitch = 0.3 * np.sin(0.9 * s), 0.25 * np.sin(0.6 * s + 0.4)
    roll[~airborne], pitch[~airborne] = 0.0, 0.0
    cr, sr, cp, sp = np.cos(roll / 2), np.sin(roll / 2), np.cos(pitch / 2), np.sin(pitch / 2)
    q = np.column_stack([cr * cp, sr * cp, cr * sp, -sr * sp])
    return t, thrust, specific_force, q


def world_acceleration(specific_force, q):
    R = fit_thrust_map._quat_rows_to_matrices(q)
    return np.einsum("nij,nj->ni", R, specific_force) + [0.0, 0.0, GRAVITY]


def ulog_topics(t, thrust, specific_force, q, with_body_acceleration=True):
    us = (t * 1e6).astype(np.int64) + 1_000_000
    topics = {"vehicle_thrust_setpoint": (
        [("uint64_t", "timestamp", 1), ("uint64_t", "timestamp_sample", 1), ("float", "xyz", 3)],
        np.column_stack([us, us, np.zeros(len(t)), np.zeros(len(t)), -thrust]))}
    topics["vehicle_attitude"] = ([("uint64_t", "timestamp", 1), ("float", "q", 4)],
                                  np.column_stack([us, q]))
    if with_body_acceleration:
        topics["vehicle_acceleration"] = ([("uint64_t", "timestamp", 1), ("float", "xyz", 3)],
                                          np.column_stack([us, specific_force]))
    else:
        a_n = world_acceleration(specific_force, q)
        topics["vehicle_local_position"] = (
            [("uint64_t", "timestamp", 1), ("float", "ax", 1), ("float", "ay", 1),
             ("float", "az", 1)], np.column_stack([us, a_n]))
    return topics


def check_fit(path, tmp_path):
    out, png = tmp_path / "map.yaml", tmp_path / "map.png"
    assert fit_thrust_map.main([str(path), "--out", str(out), "--plot", str(png)]) == 0
    fitted = np.array(yaml.safe_load(out.read_text())["vehicle"]["mavlink"]["thrust_map"])
    tau = np.linspace(5.0, 14.5, 50)
    curve_error = np.max(np.abs(np.polynomial.polynomial.polyval(tau, fitted) - true_thrust(tau)))
    assert curve_error < 3e-3, (fitted, curve_error)   # 0.7 % of hover thrust
    assert png.stat().st_size > 10_000
    return fitted, curve_error


@pytest.fixture(scope="module")
def flight():
    return synthetic_flight()


@pytest.mark.parametrize("body_acceleration", [True, False])
def test_fit_recovers_the_cubic_from_a_ulog(flight, tmp_path, body_acceleration):
    pytest.importorskip("pyulog")
    path = tmp_path / "flight.ulg"
    write_ulog(path, ulog_topics(*flight, with_body_acceleration=body_acceleration))
    check_fit(path, tmp_path)


def test_noise_free_flight_gives_the_coefficients_themselves(tmp_path):
    """With exact accelerations and no motor lag the cubic is identifiable: each coefficient
    back to 1 %. (With noise only the curve is well determined, not its coefficients.)"""
    pytest.importorskip("pyulog")
    path = tmp_path / "clean.ulg"
    write_ulog(path, ulog_topics(*synthetic_flight(lag=0.0, noise=0.0)))
    fitted, curve_error = check_fit(path, tmp_path)
    np.testing.assert_allclose(fitted, TRUE_MAP, rtol=0.01)
    assert curve_error < 1e-4


def test_fit_recovers_the_cubic_from_a_tlog(flight, tmp_path):
    os.environ["MAVLINK20"] = "1"
    from pymavlink.dialects.v20 import common
    t, thrust, specific_force, _ = flight
    mav = common.MAVLink(None, srcSystem=1, srcComponent=1)
    records = bytearray()
    for i in range(len(t)):
        stamp = struct.pack(">Q", int((1.7e9 + t[i]) * 1e6))
        if i % 2 == 0:                               # ATTITUDE_TARGET at 100 Hz
            msg = mav.attitude_target_encode(int(t[i] * 1e3), 128, [1, 0, 0, 0], 0, 0, 0,
                                             float(thrust[i]))
            records += stamp + msg.pack(mav)
        a = specific_force[i]
        msg = mav.highres_imu_encode(int(t[i] * 1e6), a[0], a[1], a[2], 0, 0, 0, 0, 0, 0, 0, 0,
                                     0, 0, 0x3F)
        records += stamp + msg.pack(mav)
    path = tmp_path / "flight.tlog"
    path.write_bytes(bytes(records))
    check_fit(path, tmp_path)


def test_thrust_map_is_clamped_and_inverted():
    m = ThrustMap([0.0, 0.05, -0.0015, 0.00004])
    tau = np.linspace(0.0, 18.0, 37)
    np.testing.assert_allclose(m.tau(m.thrust(tau)), tau, atol=1e-2)
    assert m.thrust(-5.0) == 0.0 and m.thrust(100.0) == 1.0 and m.thrust(np.nan) == 0.0
    assert m.thrust(GRAVITY) == pytest.approx(0.05 * GRAVITY - 0.0015 * GRAVITY ** 2
                                              + 0.00004 * GRAVITY ** 3)
    with pytest.raises(ValueError, match="does not increase"):
        ThrustMap([0.5, -0.01, 0.0, 0.0])
    with pytest.raises(ValueError, match="stops increasing"):
        ThrustMap([0.0, 0.05, -0.004, 0.0])
