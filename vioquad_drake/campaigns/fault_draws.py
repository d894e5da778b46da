"""Fault campaigns (`vioquad mc --faults KIND[,KIND]`): what fault each run flies with, drawn
from `FaultRanges` and written as scenario overrides (`faults.imu_bias_step.time=...`,
`faults.dropped_frame_fraction=...`), so a faulty run flies again alone with `vioquad sim ...
--set ...` like any other.

A kind is "none" or atoms joined by "+": "imu_bias_step" (a step in the IMU biases at a drawn
time: gyro and accelerometer steps of drawn magnitudes, each in a uniformly random direction)
and "camera" (= "dropped_frames+motion_blur+image_noise", each drawn on its own range). Every
run draws its kind uniformly from `kinds`.

The draws come from their own generators, seeded by SeedSequence([campaign seed, run index,
FAULT_STREAM_TAG]) and not spawned from the run's other streams (campaign.run_streams): turning
faults on leaves a run's start, pad, wind and seed draws as they were. The kind and the sizes
have a generator each, and every size is drawn whatever the kind, so run i of a sweep over
`randomisation.faults.kinds` gets the same bias time, directions and magnitudes in every cell.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

# Mixed into the run's seed: another entropy, so not a child of the run's other streams.
FAULT_STREAM_TAG = 0xFA017
CAMERA_ATOMS = ("dropped_frames", "motion_blur", "image_noise")
ATOMS = ("imu_bias_step", "camera") + CAMERA_ATOMS
DEFAULT_KINDS = ("none", "imu_bias_step", "camera", "imu_bias_step+camera")
# (field, the largest upper bound: the scenario's own limit, or None) of the size ranges.
SIZE_RANGES = (("gyro_step", None), ("accel_step", None), ("dropped_frames", 1.0),
               ("motion_blur", 50.0), ("image_noise", 100.0))


def kind_atoms(kind: str) -> tuple:
    """'imu_bias_step+camera' -> ('imu_bias_step', 'dropped_frames', 'motion_blur',
    'image_noise'); 'none' -> (). ValueError for an unknown or repeated atom."""
    if kind == "none":
        return ()
    out = []
    for atom in kind.split("+"):
        atom = atom.strip()
        if atom not in ATOMS:
            raise ValueError(f"fault kind {kind!r}: {atom!r} is not one of {['none', *ATOMS]}")
        for a in (CAMERA_ATOMS if atom == "camera" else (atom,)):
            if a in out:
                raise ValueError(f"fault kind {kind!r}: {a} given twice")
            out.append(a)
    return tuple(out)


def _range(name, value, single_is_upper=True) -> tuple:
    """A range as (lo, hi): a number is [0, x] (a size: "up to x") or [x, x] (a time)."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return (0.0, float(value)) if single_is_upper else (float(value), float(value))
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"faults {name}: expected a number or [lo, hi], got {value!r}") from None
    return lo, hi


@dataclasses.dataclass(frozen=True)
class FaultRanges:
    """What a fault campaign draws per run. Each range is [lo, hi], drawn uniformly (a single
    number x is [0, x] for a size, [x, x] for the time)."""
    kinds: tuple = DEFAULT_KINDS          # drawn uniformly per run
    bias_time: tuple = (5.0, 20.0)        # s of simulated time (the key's own clock), not of the
                                          # mission: a step must land in flight on any scenario
    gyro_step: tuple = (0.0, 0.03)        # rad/s, |step|, uniformly random direction
    accel_step: tuple = (0.0, 0.15)       # m/s^2, |step|, its own random direction
    dropped_frames: tuple = (0.0, 0.3)    # faults.dropped_frame_fraction
    motion_blur: tuple = (0.0, 2.0)       # faults.motion_blur_px (images blur from 1 px on)
    image_noise: tuple = (0.0, 3.0)       # faults.image_noise_std, grey levels

    def __post_init__(self):
        kinds = (self.kinds,) if isinstance(self.kinds, str) else tuple(self.kinds)
        if not kinds:
            raise ValueError("faults kinds: expected at least one kind")
        for k in kinds:
            if not isinstance(k, str):
                raise ValueError(f"faults kinds: expected names, got {k!r}")
            kind_atoms(k)
        object.__setattr__(self, "kinds", kinds)
        lo, hi = _range("bias_time", self.bias_time, single_is_upper=False)
        if not 0.0 <= lo <= hi:
            raise ValueError(f"faults bias_time: expected 0 <= t0 <= t1 (s), got [{lo}, {hi}]")
        object.__setattr__(self, "bias_time", (lo, hi))
        for name, top in SIZE_RANGES:
            lo, hi = _range(name, getattr(self, name))
            if not (0.0 <= lo <= hi and math.isfinite(hi)) or (top is not None and hi > top):
                bound = f" <= {top:g}" if top is not None else ""
                raise ValueError(f"faults {name}: expected 0 <= lo <= hi{bound}, got "
                                 f"[{lo}, {hi}]")
            object.__setattr__(self, name, (lo, hi))


def fault_streams(campaign_seed: int, index: int) -> dict:
    """The generators of run `index`'s fault draws: "kind" and "size"."""
    ss = np.random.SeedSequence([int(campaign_seed), int(index), FAULT_STREAM_TAG])
    kind, size = ss.spawn(2)
    return {"kind": np.random.default_rng(kind), "size": np.random.default_rng(size)}


def _unit(rng) -> np.ndarray:
    """Uniform on the sphere (a normal vector, normalised)."""
    while True:
        v = rng.normal(size=3)
        n = float(np.linalg.norm(v))
        if n > 1e-9:
            return v / n


def _uniform(rng, lo_hi) -> float:
    return float(rng.uniform(lo_hi[0], lo_hi[1]))


DIGITS = 6   # of the overrides: a 0.003 rad/s gyro step keeps three significant digits


def draw_fault(streams: dict, ranges: FaultRanges) -> dict:
    """One run's fault: its kind and, for the atoms it has, the drawn sizes (SI units, rounded
    as the overrides write them: the record says what flew; the per-kind table reads it)."""
    kind = ranges.kinds[int(streams["kind"].integers(len(ranges.kinds)))]
    rng = streams["size"]
    # Every size is drawn, in this order, whatever the kind (common random numbers).
    t = _uniform(rng, ranges.bias_time)
    gyro = np.round(_uniform(rng, ranges.gyro_step) * _unit(rng), DIGITS)
    accel = np.round(_uniform(rng, ranges.accel_step) * _unit(rng), DIGITS)
    sizes = {"dropped_frames": _uniform(rng, ranges.dropped_frames),
             "motion_blur": _uniform(rng, ranges.motion_blur),
             "image_noise": _uniform(rng, ranges.image_noise)}
    sizes = {k: round(v, DIGITS) for k, v in sizes.items()}
    atoms = kind_atoms(kind)
    fault = {"kind": kind}
    if "imu_bias_step" in atoms:
        fault.update(bias_time_s=round(t, DIGITS), gyro_step_rad_s=[float(x) for x in gyro],
                     gyro_step_norm=float(np.linalg.norm(gyro)),
                     accel_step_mps2=[float(x) for x in accel],
                     accel_step_norm=float(np.linalg.norm(accel)))
    if "dropped_frames" in atoms:
        fault["dropped_frame_fraction"] = sizes["dropped_frames"]
    if "motion_blur" in atoms:
        fault["motion_blur_px"] = sizes["motion_blur"]
    if "image_noise" in atoms:
        fault["image_noise_std"] = sizes["image_noise"]
    return fault


def _num(x: float) -> str:
    return f"{float(x):.{DIGITS}f}".rstrip("0").rstrip(".")


def _vec(v) -> str:
    return "[" + ", ".join(_num(x) for x in v) + "]"


def fault_overrides(fault: dict) -> list:
    """The scenario overrides that fly `fault` (a `draw_fault` result; 'none': none)."""
    out = []
    if "bias_time_s" in fault:
        out += [f"faults.imu_bias_step.time={_num(fault['bias_time_s'])}",
                f"faults.imu_bias_step.gyro={_vec(fault['gyro_step_rad_s'])}",
                f"faults.imu_bias_step.accel={_vec(fault['accel_step_mps2'])}"]
    for key in ("dropped_frame_fraction", "motion_blur_px", "image_noise_std"):
        if key in fault:
            out.append(f"faults.{key}={_num(fault[key])}")
    return out


def describe(fault) -> str:
    """A short line for a table: 'imu_bias_step t 12.3 s, gyro 0.021 rad/s, accel 0.08 m/s^2'."""
    if not fault:
        return "-"
    parts = []
    if "bias_time_s" in fault:
        parts.append(f"t {fault['bias_time_s']:.1f} s, gyro {fault['gyro_step_norm']:.3f} "
                     f"rad/s, accel {fault['accel_step_norm']:.3f} m/s^2")
    for key, label in (("dropped_frame_fraction", "drop {:.2f}"), ("motion_blur_px", "blur {:.1f}"
                       " px"), ("image_noise_std", "noise {:.1f}")):
        if key in fault:
            parts.append(label.format(fault[key]))
    return fault["kind"] + (" " + ", ".join(parts) if parts else "")
