"""Steady hover error in a steady wind: the hover scenario (ground-truth state) in a mean wind
of WIND_SPEED m/s along x without turbulence, held HOVER_S seconds, for the geometric
controller (with its integrator), PAMPC with its disturbance observer (the default) and PAMPC
without it (the baseline). Reported: over the last SETTLED_S seconds of the hover, the mean and
the largest horizontal and vertical distance of the true position from the hover reference.
These are physics, not timings; they sit in the bench because they are numbers to print, not a
pass/fail test (tests/control/test_pampc_closed_loop.py and test_geometric_controller.py assert
the offset-free property itself)."""

import tempfile
from pathlib import Path

import numpy as np

from vioquad_drake.core.paths import DIAGRAMS_DIR

WIND_SPEED = 5.0
HOVER_S = 20.0
SETTLED_S = 5.0
CASES = {
    "geometric": ["controller.kind=geometric"],
    "pampc": ["controller.kind=pampc"],
    "pampc_no_observer": ["controller.kind=pampc",
                          "controller.pampc.disturbance_time_constant=0.0"],
}


def settled_error(log: dict) -> dict:
    """Horizontal and vertical error statistics over the last SETTLED_S s of mode hover."""
    from vioquad_drake.core.port_types import mode_code
    t_m, modes = log["mode_t"], log["mode"][:, 0].astype(int)
    hovering = t_m[modes == mode_code("hover")]
    if len(hovering) == 0:
        return {"error": "never hovered"}
    t_end = float(hovering[-1])
    t, X = log["true_state_t"], log["true_state"]
    sel = (t >= t_end - SETTLED_S) & (t <= t_end)
    ref = np.stack([np.interp(t[sel], log["reference_t"], log["reference"][:, i])
                    for i in (1, 2, 3)], axis=1)
    err = X[sel, 0:3] - ref
    horizontal, vertical = np.linalg.norm(err[:, 0:2], axis=1), np.abs(err[:, 2])
    return {"horizontal_mean_m": float(horizontal.mean()), "horizontal_max_m": float(horizontal.max()),
            "vertical_mean_m": float(vertical.mean()), "vertical_max_m": float(vertical.max()),
            "mean_offset_m": err.mean(axis=0).tolist()}


def run(results: dict, args):
    from vioquad_drake.config.scenario import load_scenario
    from vioquad_drake.stack.simulate import simulate
    base = [f"vehicle.wind.mean=[{WIND_SPEED}, 0.0, 0.0]", f"mission.hover_time={HOVER_S}",
            f"duration={HOVER_S + 15.0}"]
    out = results.setdefault("wind_hover", {"wind_speed_mps": WIND_SPEED, "settled_s": SETTLED_S})
    for name, overrides in CASES.items():
        scenario = load_scenario(DIAGRAMS_DIR / "hover.yaml", base + overrides)
        with tempfile.TemporaryDirectory() as tmp:
            simulate(scenario, Path(tmp), progress=False)
            with np.load(Path(tmp) / "log.npz") as z:
                figures = settled_error({k: z[k] for k in z.files})
        out[name] = figures
        if "error" in figures:
            print(f"wind hover {name:20s} {figures['error']}")
            continue
        print(f"wind hover {name:20s} {WIND_SPEED:.0f} m/s: horizontal "
              f"{100 * figures['horizontal_mean_m']:5.1f} cm mean, "
              f"{100 * figures['horizontal_max_m']:5.1f} cm max; vertical "
              f"{100 * figures['vertical_mean_m']:5.1f} cm mean, "
              f"{100 * figures['vertical_max_m']:5.1f} cm max (last {SETTLED_S:.0f} s of "
              f"{HOVER_S:.0f} s)")
