#!/usr/bin/env python3
"""Fit the thesis's thrust map (5.1, Figure 5.3) from a flight log: PX4-normalised thrust in
[0, 1] as a cubic of the mass-normalised thrust tau (m/s^2).

    python tools/fit_thrust_map.py LOG.ulg|LOG.tlog [--out thrust_map.yaml] [--plot map.png]

tau at each sample comes from the recorded acceleration and attitude: with the body's specific
force f_F (FRD), the thrust acceleration along the body axis is tau = -f_F,z. From a ULog
(pyulog, `pip install pyulog`): `vehicle_thrust_setpoint` (xyz[2] = -thrust), and
`vehicle_acceleration` (the specific force in FRD), or else `vehicle_local_position` (ax, ay, az
in NED) with `vehicle_attitude` (q): f_F = R_NF^T (a_N - g_N). From a MAVLink tlog:
ATTITUDE_TARGET.thrust and HIGHRES_IMU's specific force. Both signals are low-passed with the
same zero-phase filter (so that sensor noise in tau does not flatten the fit), the setpoint is
delayed by the lag that fits best (the motors' response), samples at idle thrust and within
max(0.5 s, 3 / cutoff) of it (on the ground, take-off, landing) are dropped, and the cubic is
fitted by least squares. The YAML is a scenario fragment.
"""

import argparse
import sys
from pathlib import Path

import numpy as np

from vioquad_drake.core.port_types import GRAVITY
from vioquad_drake.hardware.thrust_map import fit_thrust_map

GRAVITY_NED = np.array([0.0, 0.0, GRAVITY])


def _quat_rows_to_matrices(q):
    w, x, y, z = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], -2)


def read_ulog(path):
    """(t_thrust, thrust, t_tau, tau) from a PX4 ULog, times in s."""
    try:
        from pyulog import ULog
    except ImportError:
        raise SystemExit("reading a ULog needs pyulog: pip install pyulog "
                         "(or pip install -e '.[hardware]')")
    topics = ["vehicle_thrust_setpoint", "vehicle_acceleration", "vehicle_local_position",
              "vehicle_attitude"]
    log = ULog(str(path), topics)
    data = {d.name: d.data for d in log.data_list if d.multi_id == 0}
    if "vehicle_thrust_setpoint" not in data:
        raise SystemExit(f"{path}: no vehicle_thrust_setpoint topic")
    sp = data["vehicle_thrust_setpoint"]
    t_sp, thrust = sp["timestamp"] * 1e-6, -sp["xyz[2]"]
    if "vehicle_acceleration" in data:
        acc = data["vehicle_acceleration"]
        return t_sp, thrust, acc["timestamp"] * 1e-6, -acc["xyz[2]"]
    if "vehicle_local_position" in data and "vehicle_attitude" in data:
        lp, att = data["vehicle_local_position"], data["vehicle_attitude"]
        t = lp["timestamp"] * 1e-6
        a_n = np.stack([lp["ax"], lp["ay"], lp["az"]], axis=1)
        t_q = att["timestamp"] * 1e-6
        q = np.stack([np.interp(t, t_q, att[f"q[{i}]"]) for i in range(4)], axis=1)
        q /= np.linalg.norm(q, axis=1, keepdims=True)
        f_f = np.einsum("nji,nj->ni", _quat_rows_to_matrices(q), a_n - GRAVITY_NED)
        return t_sp, thrust, t, -f_f[:, 2]
    raise SystemExit(f"{path}: needs vehicle_acceleration, or vehicle_local_position and "
                     "vehicle_attitude")


def read_tlog(path):
    """(t_thrust, thrust, t_tau, tau) from a MAVLink telemetry log, read by pymavlink."""
    from vioquad_drake.hardware.mavlink_link import mavutil
    log = mavutil.mavlink_connection(str(path))
    thrust, tau = [], []
    while True:
        m = log.recv_match(type=["ATTITUDE_TARGET", "HIGHRES_IMU"])
        if m is None:
            break
        if m.get_type() == "ATTITUDE_TARGET":
            thrust.append((m._timestamp, m.thrust))
        else:
            tau.append((m._timestamp, -m.zacc))
    if not thrust or not tau:
        raise SystemExit(f"{path}: needs ATTITUDE_TARGET and HIGHRES_IMU messages")
    thrust, tau = np.array(thrust), np.array(tau)
    return thrust[:, 0], thrust[:, 1], tau[:, 0], tau[:, 1]


def lowpass(t, y, cutoff_hz: float):
    """Zero-phase Butterworth on a uniform resampling of (t, y)."""
    from scipy.signal import butter, filtfilt
    dt = float(np.median(np.diff(t)))
    b, a = butter(2, min(cutoff_hz * 2 * dt, 0.99))
    return filtfilt(b, a, y)


def samples(t_sp, thrust, t_acc, tau, rate_hz=100.0, cutoff_hz=4.0, delay=None,
            min_thrust=0.05, min_tau=2.0):
    """(tau, thrust, delay): both filtered on one grid, thrust delayed, idle samples dropped."""
    t0, t1 = max(t_sp[0], t_acc[0]), min(t_sp[-1], t_acc[-1])
    grid = np.arange(t0, t1, 1.0 / rate_hz)
    if len(grid) < 50:
        raise SystemExit("the thrust setpoints and accelerations overlap for less than 0.5 s")
    thrust_f = lowpass(grid, np.interp(grid, t_sp, thrust), cutoff_hz)
    tau_f = lowpass(grid, np.interp(grid, t_acc, tau), cutoff_hz)
    # Airborne, away from take-off and landing: the filter smears the step between the idle
    # thrust on the ground (where the ground, not the rotors, holds the vehicle up) and flight.
    flying = np.interp(grid, t_sp, thrust) > min_thrust
    margin = int(np.ceil(max(0.5, 3.0 / cutoff_hz) * rate_hz))
    flying = np.convolve(~flying, np.ones(2 * margin + 1), mode="same") == 0
    candidates = [delay] if delay is not None else np.arange(0.0, 0.2001, 1.0 / rate_hz)
    best = None
    for d in candidates:
        shift = int(round(d * rate_hz))
        x, y = tau_f[shift:], thrust_f[:len(thrust_f) - shift]
        keep = flying[:len(flying) - shift] & (x > min_tau)
        if keep.sum() < 20:
            continue
        _, rms = fit_thrust_map(x[keep], y[keep])
        if best is None or rms < best[0]:
            best = (rms, x[keep], y[keep], shift / rate_hz)
    if best is None:
        raise SystemExit(f"no airborne samples (thrust > {min_thrust}, tau > {min_tau} m/s^2)")
    return best[1], best[2], best[3]


def write_yaml(path, coefficients, rms, tau, delay, source):
    c = ", ".join(f"{v:.6g}" for v in coefficients)
    Path(path).write_text(
        f"# tools/fit_thrust_map.py {source}: {len(tau)} samples, tau in "
        f"[{tau.min():.2f}, {tau.max():.2f}] m/s^2, lag {delay * 1e3:.0f} ms, RMS {rms:.4f}\n"
        f"vehicle:\n  mavlink:\n    thrust_map: [{c}]\n")


def plot(path, tau, thrust, coefficients, title):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6, 4.5))
    ax.scatter(tau, thrust, s=3, alpha=0.3, label="flight data")
    x = np.linspace(tau.min(), tau.max(), 200)
    ax.plot(x, np.polynomial.polynomial.polyval(x, coefficients), color="tab:orange", lw=2,
            label="cubic fit")
    ax.set_xlabel("mass-normalised thrust tau (m/s^2)")
    ax.set_ylabel("PX4 normalised thrust")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("log", help="PX4 ULog (.ulg) or MAVLink telemetry log (.tlog)")
    parser.add_argument("--out", default="thrust_map.yaml", help="coefficients YAML")
    parser.add_argument("--plot", default="thrust_map.png", help="figure like Figure 5.3")
    parser.add_argument("--cutoff-hz", type=float, default=4.0, help="low-pass of both signals")
    parser.add_argument("--delay", type=float, help="setpoint-to-thrust lag, s (default: fitted)")
    args = parser.parse_args(argv)
    path = Path(args.log)
    if not path.exists():
        raise SystemExit(f"{path}: no such file")
    reader = read_tlog if path.suffix == ".tlog" else read_ulog
    t_sp, thrust, t_acc, tau = reader(path)
    x, y, delay = samples(t_sp, thrust, t_acc, tau, cutoff_hz=args.cutoff_hz, delay=args.delay)
    coefficients, rms = fit_thrust_map(x, y)
    write_yaml(args.out, coefficients, rms, x, delay, path.name)
    plot(args.plot, x, y, coefficients, f"{path.name}: thrust map, RMS {rms:.4f}")
    print(f"thrust_map: [{', '.join(f'{v:.6g}' for v in coefficients)}]   "
          f"({len(x)} samples, lag {delay * 1e3:.0f} ms, RMS {rms:.4f}) -> {args.out}, {args.plot}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
