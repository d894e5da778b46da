"""Two campaigns of the same draws side by side (campaigns.comparison.compare_campaigns): the
paired bootstrap interval of the median difference against cases whose answer is known."""

import json

import numpy as np
import pytest

from vioquad_drake.campaigns.comparison import bootstrap_median_difference, compare_campaigns


def test_a_constant_shift_is_the_median_difference_with_a_zero_width_interval():
    a = np.random.default_rng(0).lognormal(size=30)
    d, lo, hi = bootstrap_median_difference(a, a + 0.25)
    assert d == pytest.approx(0.25) and lo == pytest.approx(0.25) and hi == pytest.approx(0.25)


def test_the_interval_covers_the_true_difference_about_95_percent_of_the_time():
    """Normal samples (unit spread, true median difference 0.5), 200 paired campaigns of 30."""
    rng = np.random.default_rng(1)
    covered = 0
    for _ in range(200):
        a = rng.normal(0.0, 1.0, 30)
        b = rng.normal(0.5, 1.0, 30)
        _, lo, hi = bootstrap_median_difference(a, b, resamples=2000, seed=int(rng.integers(1e9)))
        covered += lo <= 0.5 <= hi
    assert 0.85 <= covered / 200 <= 0.99


def write(dir_, values, failed=()):
    dir_.mkdir()
    with open(dir_ / "results.jsonl", "w") as f:
        for i, v in enumerate(values):
            rec = {"key": f"r{i:04d}", "status": "error" if i in failed else "ok",
                   "success": bool(v < 0.1), "metrics": {"landing_error_m": float(v)}}
            f.write(json.dumps(rec) + "\n")


def test_campaigns_pair_by_draw_and_skip_runs_either_failed(tmp_path):
    a = np.linspace(0.01, 0.3, 10)
    write(tmp_path / "a", a)
    write(tmp_path / "b", a + 0.02, failed={9})
    out = compare_campaigns(tmp_path / "a", tmp_path / "b", labels=("rendered", "measurement"),
                            metrics=("landing_error_m", "vio_ate_rmse_m"))
    row, missing = out["rows"]
    assert row["n"] == 9 and row["median_a"] == pytest.approx(np.median(a[:9]))
    assert row["median_diff"] == pytest.approx(0.02) and row["ci95"] == pytest.approx([0.02] * 2)
    assert missing["n"] == 0
    assert "rendered median" in out["table"] and "| vio_ate_rmse_m | 0 |" in out["table"]


def test_the_command_line_compares_two_campaigns_and_names_a_directory_that_is_not_one(
        tmp_path, capsys):
    from vioquad_drake.cli import main
    a = np.linspace(0.01, 0.3, 10)
    write(tmp_path / "a", a)
    write(tmp_path / "b", a + 0.02)
    out = tmp_path / "cmp"
    assert main(["compare", "--campaigns", str(tmp_path / "a"), str(tmp_path / "b"),
                 "--labels", "rendered", "measurement", "--out", str(out)]) == 0
    table = (out / "campaigns.md").read_text()
    assert "| landing_error_m | 10 |" in table and "+0.020 [+0.020, +0.020]" in table
    rows = json.loads((out / "campaigns.json").read_text())["rows"]
    assert rows[0]["median_diff"] == pytest.approx(0.02)
    (tmp_path / "empty").mkdir()
    assert main(["compare", "--campaigns", str(tmp_path / "a"), str(tmp_path / "empty"),
                 "--out", str(tmp_path / "cmp2")]) != 0
    assert "has no results.jsonl" in capsys.readouterr().err
    assert not (tmp_path / "cmp2").exists()
