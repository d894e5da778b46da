"""`vioquad sweep`: the grid, its table and plots on a tiny grid (cheap runs)."""

import json

import pytest

from vioquad_drake.campaigns.sweep import grid, parse_params, split_values
from vioquad_drake.cli import build_parser, main
from vioquad_drake.commands import sweep as sweep_cmd
from vioquad_drake.core.paths import DIAGRAMS_DIR

from tests import campaign_fakes

GT = DIAGRAMS_DIR / "sim_landing_gt.yaml"


def test_values_split_at_top_level_commas():
    assert split_values("0,0.5, 1") == ["0", "0.5", "1"]
    assert split_values("[0, 0],[1, 2]") == ["[0, 0]", "[1, 2]"]
    assert split_values("{a: 1, b: 2},x") == ["{a: 1, b: 2}", "x"]


def test_grid_is_the_cartesian_product():
    params = parse_params(["planner.fov=true,false", "search.speed=0.8,1.0,1.2"])
    cells = grid(params)
    assert len(cells) == 6
    assert cells[0] == ({"planner.fov": "true", "search.speed": "0.8"},
                        ["planner.fov=true", "search.speed=0.8"])
    assert [c[0]["search.speed"] for c in cells] == ["0.8", "1.0", "1.2"] * 2
    assert {tuple(c[1]) for c in cells} == {(f"planner.fov={a}", f"search.speed={b}")
                                            for a in ("true", "false") for b in ("0.8", "1.0", "1.2")}


@pytest.mark.parametrize("params, message", [
    ([], "give at least one"),
    (["planner.fov"], "expected key=v1,v2"),
    (["planner.fov=true,"], "no empty value"),
    (["a=1", "a=2"], "given twice"),
])
def test_bad_params(params, message):
    from vioquad_drake.config.loader import ScenarioError
    with pytest.raises(ScenarioError, match=message):
        parse_params(params)


def test_sweep_on_a_tiny_grid(tmp_path, capsys):
    args = build_parser().parse_args(
        ["sweep", str(GT), "--param", "planner.fov=true,false", "--param",
         "search.speed=0.8,1.2", "--runs", "3", "--jobs", "2", "--seed", "4",
         "--wind-max", "0.3", "--out", str(tmp_path), "--quiet"])
    assert sweep_cmd.run(args, run_fn=campaign_fakes.fake_run) == 0
    result = json.loads((tmp_path / "sweep.json").read_text())
    cells = result["cells"]
    assert [c["values"] for c in cells] == [
        {"planner.fov": a, "search.speed": b} for a in ("true", "false") for b in ("0.8", "1.2")]
    assert len(result["runs"]) == 12
    by_cell = {}
    for r in result["runs"]:
        by_cell.setdefault(r["cell"], []).append(r)
        assert r["overrides"][-2:] == cells[r["cell"]]["overrides"]   # the cell's values win
    # Common random numbers: run i draws the same start, pad, wind and seed in every cell.
    for i in range(3):
        drawn = {tuple(r["overrides"][:-2]) for r in result["runs"] if r["index"] == i}
        assert len(drawn) == 1
    for c in cells:
        runs = by_cell[c["cell"]]
        expected = sum(campaign_fakes.expected_landing_error(r["overrides"]) <= 0.1 for r in runs)
        assert c["aggregates"]["runs"] == 3 and c["aggregates"]["successes"] == expected
    # The model doubles the error without FOV: never more successes without it.
    rate = {tuple(c["values"].values()): c["aggregates"]["success_rate"] for c in cells}
    assert rate[("false", "0.8")] <= rate[("true", "0.8")]
    table = (tmp_path / "sweep.md").read_text()
    rows = [line for line in table.splitlines() if line.startswith("| true") or
            line.startswith("| false")]
    assert len(rows) == 4 and table.count("| planner.fov | search.speed | runs |") == 1
    assert f"| false | 1.2 | 3 | {100 * rate[('false', '1.2')]:.1f} |" in table
    for name in ("success_rate", "landing_error_p95", "pad_in_view_fraction", "overview"):
        assert (tmp_path / f"sweep_{name}.png").stat().st_size > 5_000
    assert "| planner.fov |" in capsys.readouterr().out


def test_sweep_rejects_a_bad_value_before_running(tmp_path, capsys):
    assert main(["sweep", str(GT), "--param", "planner.fov_method=thesis,fancy", "--runs", "1",
                 "--out", str(tmp_path), "--quiet"]) == 2
    assert "planner.fov_method" in capsys.readouterr().err
    assert not (tmp_path / "results.jsonl").exists()


def test_a_sweep_over_the_drawn_wind_speed_keeps_each_runs_heading(tmp_path):
    """randomisation.wind_speed is a campaign axis, not a scenario key: every run of a cell flies
    at that mean speed exactly, at the heading its own stream draws (the same in every cell)."""
    import math

    import yaml

    from vioquad_drake.campaigns.campaign import Randomisation, plan_runs
    cells = grid(parse_params(["randomisation.wind_speed=0,2.5,6", "planner.fov=true"]))
    specs = plan_runs(GT, 4, 3, Randomisation(), tmp_path, cells=[o for _, o in cells])
    winds = {}
    for s in specs:
        assert not any(o.startswith("randomisation.") for o in s.overrides)
        mean = [yaml.safe_load(o.split("=", 1)[1]) for o in s.overrides
                if o.startswith("vehicle.wind.mean=")][-1]
        winds.setdefault(s.index, []).append(mean)
    for i, means in winds.items():
        assert [math.hypot(w[0], w[1]) for w in means] == pytest.approx([0.0, 2.5, 6.0],
                                                                          abs=1e-4)
        heading = [math.atan2(w[1], w[0]) for w in means[1:]]
        assert heading[0] == pytest.approx(heading[1], abs=1e-3)
    assert len({round(math.atan2(m[1][1], m[1][0]), 3) for m in winds.values()}) == 4


def test_an_unknown_randomisation_key_names_the_known_ones(tmp_path):
    from vioquad_drake.campaigns.campaign import Randomisation, plan_runs
    from vioquad_drake.config.loader import ScenarioError
    with pytest.raises(ScenarioError, match="randomisation.gust.*wind_speed"):
        plan_runs(GT, 1, 0, Randomisation(), tmp_path, cells=[["randomisation.gust=1"]])
    with pytest.raises(ScenarioError, match="wind_speed"):
        plan_runs(GT, 1, 0, Randomisation(), tmp_path, cells=[["randomisation.wind_speed=-1"]])
