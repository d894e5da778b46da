"""How a campaign's run ended, beyond success: landed safely, crashed, or neither, and the rates
of each over a campaign and per drawn fault kind (campaign.aggregate, mc.md, sweep.md).

A run's outcome, from its record (status) and metrics (summary.json and campaign.flight_checks):
- "landed safely": it touched down (the first contact after take-off, outputs/metrics.touchdown)
  at <= 0.5 m/s (the whole speed relative to the surface, summary's touchdown_speed_mps: the
  vertical speed's upper bound, and success's own limit), tilted <= 30 deg at contact
  (touchdown_tilt_deg), ended on the ground (the log's last contact sample; records without it:
  summary's `landed`) and upright there (final_tilt_deg <= 30 when recorded), and is no crash.
  30 deg: the gear's feet sit 0.1 m out and 0.1 m below the CoM (models/quadrotor.sdf), so the
  vehicle tips over a pair of feet past 45 deg at rest; 30 leaves margin for the sideways slide.
  Anywhere: a safe landing off the pad (an abort landing in place) is landed safely, not success.
- "crash": it touched down and hit hard or went over: touchdown speed > 1.0 m/s (twice the safe
  limit), tilt > 60 deg at contact or at the end (past the 54.7 deg at which it tips over even
  across the diagonal pair of feet), flipped in flight (max tilt after take-off > 90 deg), or
  the contact came in a flight mode that does not descend (touchdown_mode: search, hover, ...,
  i.e. the vehicle flew into the ground; when the record has it).
- "hard landing": touched down, neither of the above (e.g. 0.7 m/s, or 40 deg at contact), or
  a touchdown missing its speed or tilt.
- "no touchdown": completed without touching down again (in the air at the end of the
  simulation); neither landed safely nor crash.
- "error" / "timeout": the run did not complete; neither, too.
Every rate is over all the campaign's runs (as the success rate): errors, time-outs and runs
still in the air count against landed safely and not as crashes.
"""

from __future__ import annotations

import math

SAFE_TOUCHDOWN_SPEED_MPS = 0.5
UPRIGHT_TILT_DEG = 30.0
CRASH_TOUCHDOWN_SPEED_MPS = 1.0
CRASH_TILT_DEG = 60.0
FLIPPED_TILT_DEG = 90.0
# Modes in which a ground contact is the mission's own descent.
DESCENT_MODES = ("landing", "abort_land", "fallback_descend", "fallback_pad_relative", "landed",
                 "aborted", "autopilot_land")
OUTCOMES = ("landed safely", "crash", "hard landing", "no touchdown", "error", "timeout")


def wilson_interval(k: int, n: int, z: float = 1.96):
    """The 95 % (z = 1.96) Wilson score interval of a rate k/n; (None, None) for n = 0."""
    if n == 0:
        return None, None
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return max(0.0, c - h), min(1.0, c + h)


def crash_reasons(m: dict) -> list:
    """Why a touched-down run is a crash (empty: it is not)."""
    out = []
    v = m.get("touchdown_speed_mps")
    if v is not None and v > CRASH_TOUCHDOWN_SPEED_MPS:
        out.append("hard impact")
    for key in ("touchdown_tilt_deg", "final_tilt_deg"):
        if m.get(key) is not None and m[key] > CRASH_TILT_DEG:
            out.append("tipped over")
            break
    if m.get("max_tilt_deg") is not None and m["max_tilt_deg"] > FLIPPED_TILT_DEG:
        out.append("flipped")
    mode = m.get("touchdown_mode")
    if mode is not None and mode not in DESCENT_MODES:
        out.append(f"ground contact in {mode}")
    return out


def touched_down(m: dict) -> bool:
    return m.get("touchdown_time_s") is not None or m.get("touchdown_speed_mps") is not None


def landing_outcome(record: dict) -> str:
    """One of OUTCOMES for a record (see the module's docstring)."""
    if record.get("status") != "ok":
        return "timeout" if record.get("status") == "timeout" else "error"
    m = record.get("metrics") or {}
    if not touched_down(m):
        return "no touchdown"
    if crash_reasons(m):
        return "crash"
    v, tilt = m.get("touchdown_speed_mps"), m.get("touchdown_tilt_deg")
    on_ground = m.get("on_ground_at_end", m.get("landed"))
    final = m.get("final_tilt_deg")
    if (on_ground and v is not None and v <= SAFE_TOUCHDOWN_SPEED_MPS and tilt is not None
            and tilt <= UPRIGHT_TILT_DEG and (final is None or final <= UPRIGHT_TILT_DEG)):
        return "landed safely"
    return "hard landing"


def fault_kind(record: dict) -> str | None:
    fault = record.get("fault")
    return fault.get("kind") if isinstance(fault, dict) else None


def _rates(records) -> dict:
    n = len(records)
    outcomes = [landing_outcome(r) for r in records]
    safe, crash = outcomes.count("landed safely"), outcomes.count("crash")
    k = sum(1 for r in records if r.get("status") == "ok" and r.get("success"))
    return {"runs": n, "successes": k, "success_rate": k / n if n else None,
            "landed_safely": safe, "landed_safely_rate": safe / n if n else None,
            "landed_safely_rate_ci95": list(wilson_interval(safe, n)),
            "crashes": crash, "crash_rate": crash / n if n else None,
            "crash_rate_ci95": list(wilson_interval(crash, n)),
            "outcomes": {o: outcomes.count(o) for o in OUTCOMES if outcomes.count(o)}}


def outcome_aggregates(records) -> dict:
    """The landed-safely and crash counts and rates (with Wilson 95 % intervals), the count of
    each outcome, and when any run drew a fault, the same per fault kind ("by_fault")."""
    records = list(records)
    out = _rates(records)
    out.pop("runs")
    out.pop("successes")
    out.pop("success_rate")
    why = {}
    for r in records:
        if landing_outcome(r) == "crash":
            for reason in crash_reasons(r["metrics"]):
                why[reason] = why.get(reason, 0) + 1
    out["crash_reasons"] = dict(sorted(why.items()))
    kinds = {}
    for r in records:
        kind = fault_kind(r)
        if kind is not None:
            kinds.setdefault(kind, []).append(r)
    if kinds:
        out["by_fault"] = {kind: _rates(rs) for kind, rs in sorted(kinds.items())}
    return out


def _pct(x) -> str:
    return "-" if x is None else f"{100 * x:.1f}"


def outcome_lines(agg: dict) -> list:
    """Markdown lines: the landed-safely and crash rates, then the per-kind table if any."""
    lo, hi = agg["landed_safely_rate_ci95"]
    clo, chi = agg["crash_rate_ci95"]
    lines = [f"landed safely {agg['landed_safely']} / {agg['runs']} = "
             f"{_pct(agg['landed_safely_rate'])} % (95 % CI {_pct(lo)}-{_pct(hi)} %); "
             f"crash {agg['crashes']} / {agg['runs']} = {_pct(agg['crash_rate'])} % "
             f"(95 % CI {_pct(clo)}-{_pct(chi)} %)", ""]
    if agg["crash_reasons"]:
        lines += ["crashes: " + ", ".join(f"{k} {v}" for k, v in agg["crash_reasons"].items()),
                  ""]
    others = {k: v for k, v in agg["outcomes"].items() if k not in ("landed safely", "crash")}
    if others:
        lines += ["other outcomes: " + ", ".join(f"{k} {v}" for k, v in others.items()), ""]
    if agg.get("by_fault"):
        lines += ["| fault | runs | success % | landed safely % | crash % | no touchdown |",
                  "|---|---|---|---|---|---|"]
        for kind, a in agg["by_fault"].items():
            lines.append(f"| {kind} | {a['runs']} | {_pct(a['success_rate'])} | "
                         f"{_pct(a['landed_safely_rate'])} | {_pct(a['crash_rate'])} | "
                         f"{a['outcomes'].get('no touchdown', 0)} |")
        lines.append("")
    return lines
