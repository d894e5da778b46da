"""Campaigns of randomised runs (`vioquad mc`, `vioquad sweep`): what each run is, whether it
succeeded, and the aggregates and tables over many.

A run is a `RunSpec`: the scenario file plus `key=value` overrides (the randomised start, pad
pose, wind and sensor-noise seed, then any sweep cell and `--set` values). The overrides are the
whole difference from the file, so a record can be flown again with `vioquad sim SCENARIO --set
...`. Randomisation draws from numpy's SeedSequence([campaign seed, run index]) (one child
stream per quantity): a run's draws depend on nothing else (not the number of runs, the order
they finish or the backend). A fault campaign (Randomisation.faults) adds a drawn fault per run
from streams of its own (fault_draws.py); the outcomes beyond success (landed safely, crash)
and their rates are outcomes.py.

Executing runs (process pool or Ray) is campaign_exec.py; this module is pure bookkeeping.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import shlex
from pathlib import Path

import numpy as np

from vioquad_drake.campaigns.fault_draws import FaultRanges
from vioquad_drake.campaigns.outcomes import (landing_outcome, outcome_aggregates, outcome_lines,
                                              wilson_interval)

# Success of a run: disarmed on the pad, accurate, soft, upright, in time.
MAX_LANDING_ERROR_M = 0.10
MAX_TOUCHDOWN_SPEED_MPS = 0.5
MAX_TILT_DEG = 45.0

RESULTS_JSONL = "results.jsonl"
# Measured per run and different on every machine: kept in the records, left out of tables.
WALL_TIME_FIELDS = ("wall_time_s", "realtime_factor", "controller_solve_ms_median",
                    "controller_solve_ms_p99", "planner_solve_ms_median")
# The table's metrics (summary.json keys, plus the run's own checks).
TABLE_METRICS = ("landing_error_m", "touchdown_speed_mps", "touchdown_lateral_speed_mps",
                 "touchdown_tilt_deg", "time_to_land_s",
                 "pad_in_view_fraction", "pad_pixel_dist_mean_px", "pad_pixel_dist_max_px",
                 "pad_estimate_error_m", "max_tilt_deg")


@dataclasses.dataclass(frozen=True)
class Randomisation:
    """What `vioquad mc` draws per run (lengths in m, speeds in m/s)."""
    start_radius: float = 0.3      # start uniform in a disc around the scenario's take-off point
    pad_margin: float = 0.5        # pad centre this far inside the search area
    pad_yaw: bool = True           # pad yaw uniform in [-pi, pi)
    wind_max: float = 5.0          # mean horizontal wind speed uniform in [0, max], any heading
    wind_speed: float | None = None  # this mean speed exactly instead, any heading (a sweep's axis)
    turbulence: tuple = ("light",)  # Dryden intensity drawn uniformly from these ("" for none)
    seed: bool = True              # scenario seed (sensor noise, turbulence) drawn per run
    faults: FaultRanges | None = None  # a fault per run drawn from these (None: no fault draws)

    def __post_init__(self):
        for name in ("start_radius", "pad_margin", "wind_max", "wind_speed"):
            if getattr(self, name) is not None and getattr(self, name) < 0:
                raise ValueError(f"randomisation {name}: expected >= 0, got {getattr(self, name)}")
        from vioquad_drake.config.wind_config import W20_OF_INTENSITY_KT
        allowed = ("", "none") + tuple(W20_OF_INTENSITY_KT)
        bad = [t for t in self.turbulence if t not in allowed]
        if bad or not self.turbulence:
            raise ValueError(f"randomisation turbulence: expected some of {list(allowed)}, got "
                             f"{list(self.turbulence)}")
        if self.faults is not None and not isinstance(self.faults, FaultRanges):
            raise ValueError(f"randomisation faults: expected FaultRanges, got {self.faults!r}")


@dataclasses.dataclass
class RunSpec:
    key: str                 # unique in the campaign: "r0007", or "c02-r0007" in a sweep
    index: int               # randomisation stream index
    scenario: str            # the scenario file
    overrides: list          # key=value, applied in order
    seed: int                # the scenario seed the run flies with
    run_dir: str             # where the run writes summary.json, log.npz, ...
    cell: int | None = None  # sweep cell
    timeout_s: float | None = None
    scenario_text: str = ""  # the file's text, for workers that do not share the driver's files
    fault: dict | None = None  # the drawn fault (fault_draws.draw_fault), in a fault campaign

    def command(self) -> str:
        """The `vioquad sim` line that flies this run again."""
        parts = ["vioquad", "sim", self.scenario, "--out", self.run_dir]
        for o in self.overrides:
            parts += ["--set", o]
        return shlex.join(parts)


def _fmt(x: float) -> str:
    return f"{float(x):.4f}".rstrip("0").rstrip(".") if math.isfinite(x) else repr(x)


STREAMS = ("start", "pad", "wind", "seed")


def run_streams(campaign_seed: int, index: int) -> dict:
    """One independent generator per randomised quantity of run `index`: a change in how one
    is drawn (e.g. more pad rejections in a smaller area) leaves the others as they were."""
    children = np.random.SeedSequence([int(campaign_seed), int(index)]).spawn(len(STREAMS))
    return {name: np.random.default_rng(c) for name, c in zip(STREAMS, children)}


def randomise(scenario, streams: dict, cfg: Randomisation) -> list:
    """Overrides for one run of `scenario` (already loaded with the campaign's own --set),
    drawn from `run_streams`."""
    from vioquad_drake.config.loader import ScenarioError
    out = []
    p0 = list(scenario.vehicle.initial_position)
    rng = streams["start"]
    r, a = cfg.start_radius * math.sqrt(rng.uniform()), rng.uniform(-math.pi, math.pi)
    start = [p0[0] + r * math.cos(a), p0[1] + r * math.sin(a)] + p0[2:]
    out.append("vehicle.initial_position=[" + ", ".join(_fmt(v) for v in start) + "]")

    pad = scenario.pad
    margin = max(cfg.pad_margin, pad.size / 2.0)
    if pad.motion.kind != "still":
        margin += pad.motion.extent     # the platform's path stays inside the area
    x_lo, x_hi = scenario.search.x_range[0] + margin, scenario.search.x_range[1] - margin
    ys = scenario.search.y_lines
    y_lo, y_hi = min(ys) + margin, max(ys) - margin
    if x_lo > x_hi or y_lo > y_hi:
        raise ScenarioError(f"{scenario.name}: the search area less a {margin:g} m margin is "
                            "empty; widen search.x_range / search.y_lines or lower --pad-margin")
    # The pad must not lie under the vehicle at the start: half its diagonal plus the arms.
    keep_out = pad.size / math.sqrt(2.0) + 0.4
    rng = streams["pad"]
    for _ in range(1000):
        xy = [rng.uniform(x_lo, x_hi), rng.uniform(y_lo, y_hi)]
        if math.hypot(xy[0] - start[0], xy[1] - start[1]) >= keep_out:
            break
    else:
        raise ScenarioError(f"{scenario.name}: no pad position in the search area is "
                            f"{keep_out:.2f} m from the start")
    out.append("pad.position=[" + ", ".join(_fmt(v) for v in xy + [pad.position[2]]) + "]")
    if cfg.pad_yaw:
        out.append(f"pad.yaw={_fmt(rng.uniform(-math.pi, math.pi))}")

    rng = streams["wind"]
    wind, heading = cfg.wind_max * rng.uniform(), rng.uniform(-math.pi, math.pi)
    if cfg.wind_speed is not None:   # the same heading draw: cells of a sweep differ by speed
        wind = cfg.wind_speed
    base = scenario.vehicle.wind.mean
    out.append("vehicle.wind.mean=[" + ", ".join(_fmt(v) for v in (
        base[0] + wind * math.cos(heading), base[1] + wind * math.sin(heading), base[2])) + "]")
    intensity = cfg.turbulence[int(rng.integers(len(cfg.turbulence)))]
    if intensity not in ("", "none"):
        # One strength only: the drawn intensity replaces the scenario's own.
        out += [f"vehicle.wind.turbulence.intensity={intensity}",
                "vehicle.wind.turbulence.w20=0.0", "vehicle.wind.turbulence.sigma=0.0"]
    if cfg.seed:
        out.append(f"seed={int(streams['seed'].integers(0, 2**31 - 1))}")
    return out


RANDOMISATION_PREFIX = "randomisation."
FAULTS_PREFIX = "faults."   # randomisation.faults.<FaultRanges field>: a sweep over fault draws


def randomisation_overrides(cfg: Randomisation, cell) -> tuple:
    """(Randomisation, scenario overrides) of a sweep cell: `randomisation.<field>=value`
    entries set what the campaign draws (e.g. randomisation.wind_speed=4: a 4 m/s mean wind
    at the drawn heading; randomisation.faults.kinds=camera: every run draws a camera fault),
    the rest are scenario keys."""
    import yaml

    from vioquad_drake.config.loader import ScenarioError
    changes, rest, faults = {}, [], {}
    names = {f.name for f in dataclasses.fields(Randomisation)} - {"faults"}
    for o in cell:
        key, _, text = o.partition("=")
        if not key.startswith(RANDOMISATION_PREFIX):
            rest.append(o)
            continue
        name = key[len(RANDOMISATION_PREFIX):]
        if name.startswith(FAULTS_PREFIX):
            faults[name[len(FAULTS_PREFIX):]] = yaml.safe_load(text)
            continue
        if name not in names:
            raise ScenarioError(f"{key}: not a randomisation setting; expected one of "
                                f"{sorted(names)}")
        value = yaml.safe_load(text)
        changes[name] = tuple(value) if isinstance(value, list) else value
    try:
        if faults:
            fields = {f.name for f in dataclasses.fields(FaultRanges)}
            bad = sorted(set(faults) - fields)
            if bad:
                raise ValueError(f"{RANDOMISATION_PREFIX}{FAULTS_PREFIX}{bad[0]}: not a fault "
                                 f"range; expected one of {sorted(fields)}")
            changes["faults"] = dataclasses.replace(cfg.faults or FaultRanges(), **faults)
        return dataclasses.replace(cfg, **changes), rest
    except (TypeError, ValueError) as e:
        raise ScenarioError(f"sweep cell {list(cell)}: {e}") from None


def plan_runs(scenario_path, runs: int, campaign_seed: int, cfg: Randomisation, out_dir,
              base_overrides=(), cells=None, timeout_s=None) -> list:
    """The campaign's RunSpecs. `cells`: a list of override lists (a sweep), else one cell.
    Randomisation is drawn from the scenario as each cell changes it; run i of every cell uses
    stream i (common random numbers: cells differ by their overrides, not by luck)."""
    from vioquad_drake.campaigns.fault_draws import draw_fault, fault_overrides, fault_streams
    from vioquad_drake.config.loader import ScenarioError
    from vioquad_drake.config.scenario import load_scenario
    from vioquad_drake.core.paths import ScenarioNotFound, find_scenario
    try:                 # by path, then among the packaged scenarios by name
        scenario_path = str(find_scenario(scenario_path).resolve())
    except ScenarioNotFound as e:
        raise ScenarioError(str(e)) from None
    text = Path(scenario_path).read_text()
    out_dir = Path(out_dir).resolve()
    specs = []
    for c, cell in enumerate(cells if cells is not None else [[]]):
        cell_cfg, cell = randomisation_overrides(cfg, cell)
        # The campaign's --set and the cell's values win over the randomised ones.
        fixed = list(base_overrides) + list(cell)
        scenario = load_scenario(scenario_path, fixed)
        for i in range(runs):
            overrides = randomise(scenario, run_streams(campaign_seed, i), cell_cfg)
            fault = None
            if cell_cfg.faults is not None:
                fault = draw_fault(fault_streams(campaign_seed, i), cell_cfg.faults)
                overrides += fault_overrides(fault)
            overrides += fixed
            key = f"r{i:04d}" if cells is None else f"c{c:02d}-r{i:04d}"
            seeds = [o.split("=", 1)[1] for o in overrides if o.startswith("seed=")]
            seed = int(seeds[-1]) if seeds else int(scenario.seed)
            specs.append(RunSpec(key=key, index=i, scenario=scenario_path, overrides=overrides,
                                 seed=seed, run_dir=str(out_dir / "runs" / key),
                                 cell=None if cells is None else c, timeout_s=timeout_s,
                                 scenario_text=text, fault=fault))
    return specs


# ---- one run's checks -------------------------------------------------------------------------

def flight_checks(arrays: dict) -> dict:
    """From a run's log: the largest tilt from take-off on (deg), the touchdown time, and how
    it ended: on the ground (the last contact sample) and its tilt there (deg)."""
    from vioquad_drake.core.port_types import mode_code
    from vioquad_drake.outputs.metrics import first_time, touchdown
    t_mode, modes = arrays["mode"]
    takeoff, _ = (first_time(t_mode, modes[:, 0].astype(int) == mode_code("takeoff"))
                  if len(t_mode) else (None, None))
    t, X = arrays["true_state"]
    q = X[:, 6:10] / np.linalg.norm(X[:, 6:10], axis=1, keepdims=True)
    # The body z axis's world z component: R_33 = 1 - 2 (qx^2 + qy^2).
    cos_tilt = np.clip(1.0 - 2.0 * (q[:, 1] ** 2 + q[:, 2] ** 2), -1.0, 1.0)
    sel = t >= takeoff if takeoff is not None else np.zeros(len(t), bool)
    tilt = float(np.degrees(np.arccos(cos_tilt[sel].min()))) if np.any(sel) else 0.0
    t_touch, _ = touchdown(arrays, takeoff)
    _, contact = arrays["gear_contact"]
    return {"max_tilt_deg": tilt, "touchdown_time_s": t_touch,
            "on_ground_at_end": bool(len(contact) and contact[-1, 0] > 0.5),
            "final_tilt_deg": float(np.degrees(np.arccos(cos_tilt[-1]))) if len(t) else None}


def mode_at(modes, t):
    """The mode at time t of summary.json's mode changes [[t, name], ...] (None before any)."""
    current = None
    for t_change, name in modes or []:
        if t_change > t + 1e-9:
            break
        current = name
    return current


def run_metrics(summary: dict, arrays: dict, scenario) -> dict:
    """What `judge` reads about a run: its summary.json, the log's checks, and the scenario's
    landing target and time limit."""
    from vioquad_drake.outputs.metrics import lands_on_pad
    checks = flight_checks(arrays)
    t_touch = checks["touchdown_time_s"]
    # Which mode met the ground: a contact outside a descent is a crash (outcomes.py).
    touch_mode = mode_at(summary.get("modes"), t_touch) if t_touch is not None else None
    return {**summary, **checks, "touchdown_mode": touch_mode,
            "lands_on_pad": lands_on_pad(scenario),
            "time_limit_s": min(scenario.mission.time_limit, scenario.duration)}


def judge(m: dict) -> tuple:
    """(success, reasons) of a run's metrics by the criteria above."""
    reasons = []
    if not m.get("landed"):
        reasons.append("not landed")
    if m.get("lands_on_pad", True):
        e = m.get("landing_error_m")
        if e is None or e > MAX_LANDING_ERROR_M:
            reasons.append("landing error" if e is not None else "no landing error")
    v = m.get("touchdown_speed_mps")
    if v is None or v > MAX_TOUCHDOWN_SPEED_MPS:
        reasons.append("touchdown speed" if v is not None else "no touchdown")
    if m.get("max_tilt_deg") is None or m["max_tilt_deg"] > MAX_TILT_DEG:
        reasons.append("tilt")
    t, limit = m.get("touchdown_time_s"), m.get("time_limit_s")
    if t is not None and limit is not None and t > limit:
        reasons.append("time limit")
    return not reasons, reasons


# ---- results on disk --------------------------------------------------------------------------

class ResultStore:
    """results.jsonl: one record per line, appended as runs finish (flushed and synced, so an
    interrupted campaign loses at most the runs in flight). A torn last line is ignored."""

    def __init__(self, path):
        self.path = Path(path)

    def load(self) -> dict:
        records = {}
        if not self.path.is_file():
            return records
        for line in self.path.read_text().splitlines():
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue
            if isinstance(rec, dict) and "key" in rec:
                records[rec["key"]] = rec      # a retried run's later line wins
        return records

    def lock(self):
        """Hold DIR's lock for a campaign: two drivers appending to one file would run the
        same runs twice. Released when the returned file is closed (or the process ends)."""
        import fcntl

        from vioquad_drake.config.loader import ScenarioError
        self.path.parent.mkdir(parents=True, exist_ok=True)
        f = open(self.path.with_suffix(".lock"), "w")
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            f.close()
            raise ScenarioError(f"--out {self.path.parent}: another campaign is running there "
                                "(wait for it, or use another --out)") from None
        return f

    def append(self, record: dict):
        self.path.parent.mkdir(parents=True, exist_ok=True)
        torn = False
        if self.path.is_file() and self.path.stat().st_size:
            with open(self.path, "rb") as f:
                f.seek(-1, os.SEEK_END)
                torn = f.read(1) != b"\n"     # an interrupted write: start a new line
        with open(self.path, "a") as f:
            f.write(("\n" if torn else "") + json.dumps(record) + "\n")
            f.flush()
            os.fsync(f.fileno())


def pending_specs(specs, done: dict, retry_failed: bool = False) -> list:
    """The specs still to run; a recorded run with other overrides is another campaign."""
    from vioquad_drake.config.loader import ScenarioError
    todo = []
    for s in specs:
        rec = done.get(s.key)
        if rec is None:
            todo.append(s)
            continue
        if rec.get("overrides") != s.overrides or rec.get("scenario") != s.scenario:
            raise ScenarioError(f"{RESULTS_JSONL}: run {s.key} was recorded with other "
                                "settings (scenario, seed or overrides); use another --out "
                                "to start a new campaign")
        if retry_failed and rec.get("status") != "ok":
            todo.append(s)
    return todo


# ---- aggregates and tables ----------------------------------------------------------------------

def _stats(values) -> dict:
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], dtype=float)
    if not len(v):
        return {"n": 0, "mean": None, "median": None, "p95": None, "max": None}
    return {"n": int(len(v)), "mean": float(np.mean(v)), "median": float(np.median(v)),
            "p95": float(np.percentile(v, 95)), "max": float(np.max(v))}


def aggregate(records) -> dict:
    """Over a list of records (any order): counts, success rate, the landed-safely and crash
    rates (and per drawn fault kind: outcomes.py), per-metric statistics."""
    records = sorted(records, key=lambda r: r["key"])
    n = len(records)
    ok = [r for r in records if r["status"] == "ok"]
    k = sum(1 for r in ok if r["success"])
    reasons = {}
    for r in records:
        for why in (r["reasons"] if r["status"] == "ok" else [r["status"]]):
            reasons[why] = reasons.get(why, 0) + 1
    lo, hi = wilson_interval(k, n)
    agg = {"runs": n, "completed": len(ok), "errors": n - len(ok), "successes": k,
           "success_rate": k / n if n else None, "success_rate_ci95": [lo, hi],
           "failure_reasons": dict(sorted(reasons.items())), **outcome_aggregates(records)}
    for name in TABLE_METRICS:
        agg[name] = _stats(r["metrics"].get(name) for r in ok)
    return agg


def format_cell(x, digits=3) -> str:
    return "-" if x is None else f"{x:.{digits}f}"


def _pct(x) -> str:
    return "-" if x is None else f"{100 * x:.1f}"


def metrics_table(agg: dict, title: str = "") -> str:
    """Markdown: the success line, the landed-safely and crash rates (and per fault kind), then
    one row per metric."""
    lo, hi = agg["success_rate_ci95"]
    lines = [f"## {title}", ""] if title else []
    lines += [f"success {agg['successes']} / {agg['runs']} = {_pct(agg['success_rate'])} % "
              f"(95 % CI {_pct(lo)}-{_pct(hi)} %); completed {agg['completed']}, "
              f"errors {agg['errors']}", ""]
    if agg["failure_reasons"]:
        lines += ["failures: " + ", ".join(f"{k} {v}" for k, v in agg["failure_reasons"].items()),
                  ""]
    lines += outcome_lines(agg)
    lines += ["| metric | n | mean | median | p95 | max |", "|---|---|---|---|---|---|"]
    for name in TABLE_METRICS:
        s = agg[name]
        lines.append(f"| {name} | {s['n']} | " + " | ".join(
            format_cell(s[k]) for k in ("mean", "median", "p95", "max")) + " |")
    return "\n".join(lines) + "\n"


def runs_table(records) -> str:
    """Markdown: one row per run (key, seed, success, outcome, the main metrics and, in a
    fault campaign, the drawn fault)."""
    from vioquad_drake.campaigns.fault_draws import describe
    cols = ("landing_error_m", "touchdown_speed_mps", "touchdown_tilt_deg", "time_to_land_s",
            "pad_in_view_fraction", "pad_pixel_dist_max_px", "max_tilt_deg")
    records = list(records)
    faulty = any(r.get("fault") for r in records)
    lines = ["| run | seed | status | success | outcome | " + " | ".join(cols) + " | "
             + ("fault | " if faulty else "") + "reasons |",
             "|" + "---|" * (len(cols) + 6 + faulty)]
    for r in sorted(records, key=lambda r: r["key"]):
        m = r.get("metrics") or {}
        why = ", ".join(r["reasons"]) if r["status"] == "ok" else (r.get("error") or "")[:80]
        lines.append(f"| {r['key']} | {r['seed']} | {r['status']} | "
                     f"{'yes' if r['success'] else 'no'} | {landing_outcome(r)} | "
                     + " | ".join(format_cell(m.get(c)) for c in cols)
                     + (f" | {describe(r.get('fault'))}" if faulty else "") + f" | {why} |")
    return "\n".join(lines) + "\n"


def table_view(records) -> list:
    """Records without what depends on the machine (wall times, workers, attempts)."""
    out = []
    for r in sorted(records, key=lambda r: r["key"]):
        # Where (--out) and how (backend, worker, attempt) a run went are not its results.
        r = {k: v for k, v in r.items()
             if k not in ("wall_time_s", "worker", "attempt", "run_dir", "command", "traceback")}
        r["metrics"] = {k: v for k, v in (r.get("metrics") or {}).items()
                        if k not in WALL_TIME_FIELDS}
        out.append(r)
    return out
