"""Parameter sweeps (`vioquad sweep`): the cartesian grid of `--param key=v1,v2,...` scenario
overrides, its per-cell aggregates, the table (success, landed-safely and crash rates: as
`vioquad mc`, campaigns/outcomes.py) and a plot per metric against the swept values."""

from __future__ import annotations

import itertools
import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import yaml  # noqa: E402

from vioquad_drake.campaigns.campaign import format_cell  # noqa: E402

# (name, aggregate path, axis label) of the plotted metrics.
PLOTTED = (("success_rate", ("success_rate",), "success rate"),
           ("landing_error_p95", ("landing_error_m", "p95"), "landing error p95 (m)"),
           ("pad_in_view_fraction", ("pad_in_view_fraction", "mean"),
            "pad-in-view fraction (mean)"))


AXIS_LABELS = {"randomisation.wind_speed": "mean wind speed (m/s), at the drawn headings",
               "randomisation.faults.kinds": "fault kind drawn",
               "randomisation.faults.gyro_step": "gyro bias step magnitude (rad/s)",
               "randomisation.faults.accel_step": "accelerometer bias step magnitude (m/s^2)"}


def split_values(text: str) -> list:
    """`a,b,[1, 2],{x: 1}` -> ['a', 'b', '[1, 2]', '{x: 1}']: commas inside brackets stay."""
    out, depth, cur = [], 0, ""
    for ch in text:
        if ch in "[{(":
            depth += 1
        elif ch in "]})":
            depth -= 1
        if ch == "," and depth == 0:
            out.append(cur.strip())
            cur = ""
        else:
            cur += ch
    out.append(cur.strip())
    return out


def parse_params(params) -> list:
    """['key=v1,v2', ...] -> [(key, [v1, v2]), ...]; raises ScenarioError on a bad one."""
    from vioquad_drake.config.loader import ScenarioError
    out, seen = [], set()
    for p in params:
        if "=" not in p:
            raise ScenarioError(f"--param {p!r}: expected key=v1,v2,...")
        key, text = p.split("=", 1)
        key = key.strip()
        values = split_values(text)
        if not key or any(v == "" for v in values):
            raise ScenarioError(f"--param {p!r}: expected key=v1,v2,... with no empty value")
        if key in seen:
            raise ScenarioError(f"--param {key}: given twice")
        seen.add(key)
        out.append((key, values))
    if not out:
        raise ScenarioError("--param: give at least one key=v1,v2,...")
    return out


def grid(params) -> list:
    """The cells: a list of (values dict, overrides list), first parameter slowest."""
    keys = [k for k, _ in params]
    cells = []
    for combo in itertools.product(*[v for _, v in params]):
        cells.append((dict(zip(keys, combo)), [f"{k}={v}" for k, v in zip(keys, combo)]))
    return cells


def _get(agg, path):
    v = agg
    for p in path:
        v = v.get(p) if isinstance(v, dict) else None
    return v


def sweep_table(params, cells) -> str:
    """Markdown: one row per cell. `cells`: dicts with 'values' and 'aggregates'."""
    keys = [k for k, _ in params]
    cols = ["runs", "success %", "landed safely %", "crash %", "landing error mean",
            "landing error p95",
            "touchdown speed p95", "time to land mean", "pad in view mean",
            "pad px dist max median"]
    lines = ["| " + " | ".join(keys + cols) + " |", "|" + "---|" * (len(keys) + len(cols))]
    for c in cells:
        a = c["aggregates"]
        rate = a["success_rate"]
        row = [c["values"][k] for k in keys] + [
            str(a["runs"]), "-" if rate is None else f"{100 * rate:.1f}",
            _pct(a.get("landed_safely_rate")), _pct(a.get("crash_rate")),
            format_cell(_get(a, ("landing_error_m", "mean"))),
            format_cell(_get(a, ("landing_error_m", "p95"))),
            format_cell(_get(a, ("touchdown_speed_mps", "p95"))),
            format_cell(_get(a, ("time_to_land_s", "mean")), 2),
            format_cell(_get(a, ("pad_in_view_fraction", "mean"))),
            format_cell(_get(a, ("pad_pixel_dist_max_px", "median")), 1)]
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


def _pct(x) -> str:
    return "-" if x is None else f"{100 * x:.1f}"


def _as_number(text):
    try:
        v = yaml.safe_load(text)
    except yaml.YAMLError:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    return float(v)


def plot_sweep(params, cells, out_dir) -> list:
    """One PNG per metric, and sweep_overview.png with the success rate and the landing error
    side by side (the envelope at a glance): x = the first swept key (numeric axis when its
    values are numbers, else categorical), one line per combination of the other keys."""
    from pathlib import Path
    out_dir = Path(out_dir)
    key0, values0 = params[0]
    numbers = [_as_number(v) for v in values0]
    numeric = all(n is not None for n in numbers)
    xs = numbers if numeric else list(range(len(values0)))
    others = [k for k, _ in params[1:]]
    groups = {}
    for c in cells:
        label = ", ".join(f"{k}={c['values'][k]}" for k in others)
        groups.setdefault(label, {})[c["values"][key0]] = c["aggregates"]
    paths = []
    fig, axes = plt.subplots(1, 2, figsize=(11.0, 4.2))
    for ax, (name, path, ylabel) in zip(axes, PLOTTED[:2]):
        _draw_metric(ax, name, path, ylabel, groups, values0, xs, numeric, key0, others,
                     title=False)
    fig.tight_layout()
    paths.append(out_dir / "sweep_overview.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    for name, path, ylabel in PLOTTED:
        fig, ax = plt.subplots(figsize=(7.0, 4.2))
        _draw_metric(ax, name, path, ylabel, groups, values0, xs, numeric, key0, others)
        fig.tight_layout()
        p = out_dir / f"sweep_{name}.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)
    return paths


def _draw_metric(ax, name, path, ylabel, groups, values0, xs, numeric, key0, others,
                 title=True):
    """One metric's lines (and the success rate's Wilson band) on `ax`."""
    for label, by_value in groups.items():
        ys = [_get(by_value.get(v, {}), path) for v in values0]
        y = [math.nan if v is None else v for v in ys]
        line, = ax.plot(xs, y, "o-", label=label or None)
        if name == "success_rate":
            lo = [by_value[v]["success_rate_ci95"][0] for v in values0 if v in by_value]
            hi = [by_value[v]["success_rate_ci95"][1] for v in values0 if v in by_value]
            if len(lo) == len(xs) and None not in lo:
                ax.fill_between(xs, lo, hi, color=line.get_color(), alpha=0.15, lw=0)
    if not numeric:
        ax.set_xticks(xs)
        ax.set_xticklabels(values0)
    if name == "success_rate" or name == "pad_in_view_fraction":
        ax.set_ylim(-0.05, 1.05)
    ax.set_xlabel(AXIS_LABELS.get(key0, key0))
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    if others:
        ax.legend(fontsize=8)
    if title:
        ax.set_title(f"{ylabel} against {AXIS_LABELS.get(key0, key0)}", fontsize=10)
