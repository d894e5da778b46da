"""Synthetic runs with a pad track known in closed form, for the thesis figures and compare.

The vehicle hovers level at yaw 0, then (landing phase, t in [4, 7]) descends from z = 1.0 at
0.3 m/s onto the pad at (4, 4, 0) while closing an offset `d` along world x linearly to 0.
With the down camera 0.05 m below the body and image up = body forward, the pad centre is at
u = cx, v = cy + f d / (z - 0.05): below the principal point for d > 0 (the pad behind).
"""

import json

import numpy as np

from vioquad_drake.config.scenario import Scenario, dump_scenario
from vioquad_drake.core.camera_model import CameraModel
from vioquad_drake.core.port_types import MODES, REFERENCE_KINDS, kind_code, mode_code
from vioquad_drake.outputs.metrics import compute_summary

T_LAND, T_TOUCH = 4.0, 7.0
F, CX, CY = 317.07, 319.5, 239.5


def offset(t, d0):
    return np.where(t < T_LAND, d0, d0 * np.clip(1.0 - (t - T_LAND) / (T_TOUCH - T_LAND), 0, 1))


def height(t):
    z = np.where(t < 1.0, 0.1, 1.0)
    return np.where(t >= T_LAND, np.maximum(1.0 - 0.3 * (t - T_LAND), 0.1), z)


def synthetic_arrays(d0: float, tilt_spike_deg: float = 0.0) -> dict:
    """A run's arrays (flight_log layout); a roll of `tilt_spike_deg` at t = 3 s if given."""
    t = np.round(np.arange(0.0, 10.0, 0.01), 6)
    X = np.zeros((len(t), 13))
    X[:, 0] = 4.0 + offset(t, d0)
    X[:, 1] = 4.0
    X[:, 2] = height(t)
    X[:, 3] = np.gradient(X[:, 0], t)
    X[:, 5] = np.gradient(X[:, 2], t)
    X[:, 6] = 1.0
    if tilt_spike_deg:
        i = int(np.argmin(abs(t - 3.0)))
        half = np.radians(tilt_spike_deg) / 2.0
        X[i, 6], X[i, 7] = np.cos(half), np.sin(half)
    contact = ((t < 1.0) | (t >= T_TOUCH)).astype(float)[:, None]
    modes = np.full((len(t), 1), mode_code("idle"))
    modes[t >= 0.5] = mode_code("takeoff")
    modes[t >= 2.0] = mode_code("search")
    modes[t >= T_LAND] = mode_code("landing")
    modes[t >= T_TOUCH + 0.1] = mode_code("landed")
    ref = np.zeros((len(t), 15))
    ref[:, 0] = np.where(t >= T_LAND, kind_code("landing"), kind_code("search"))
    pad = np.zeros((len(t), 13))
    pad[:, 0:2] = 4.0
    pad[:, 6] = 1.0
    frames = np.arange(0, len(t), 3)
    return {"true_state": (t, X), "gear_contact": (t, contact), "mode": (t, modes),
            "reference": (t, ref), "true_pad_state": (t, pad),
            "control": (t, np.zeros((len(t), 4))),
            "true_state_at_frames": (t[frames], X[frames])}


def expected_track(d0: float, arrays: dict):
    """(t, u, v) of the pad centre at the frames of the landing phase, in closed form."""
    t, _ = arrays["true_state_at_frames"]
    t = t[(t >= T_LAND) & (t <= T_TOUCH + 0.1 + 1e-9)]
    v = CY + F * offset(t, d0) / (height(t) - 0.05)
    return t, np.full_like(t, CX), v


def search_scenario(name: str) -> Scenario:
    scenario = Scenario()
    scenario.name = name
    scenario.mission.kind = "search_and_land"
    return scenario


def write_run_dir(path, arrays: dict, scenario: Scenario) -> dict:
    """A `vioquad sim`-style output directory: log.npz, summary.json, scenario.yaml."""
    path.mkdir(parents=True, exist_ok=True)
    flat = {"mode_names": np.array(MODES), "reference_kinds": np.array(REFERENCE_KINDS)}
    for name, (t, data) in arrays.items():
        flat[f"{name}_t"], flat[name], flat[f"{name}_columns"] = t, data, np.array([])
    np.savez_compressed(path / "log.npz", **flat)
    camera = CameraModel.from_camera_config(scenario.sensors.down_camera)
    summary = compute_summary(arrays, scenario, camera, 1.0, {})
    (path / "summary.json").write_text(json.dumps(summary))
    (path / "scenario.yaml").write_text(dump_scenario(scenario))
    return summary
