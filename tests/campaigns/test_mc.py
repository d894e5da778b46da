"""`vioquad mc`: randomisation inside its ranges and reproducible per run,
the success rule, the flight checks, aggregates, the progress bar and the command itself
(with a cheap injected run function; the real runs are in test_campaign.py)."""

import io
import json
import math
import sys

import numpy as np
import pytest
import yaml

from vioquad_drake.campaigns.campaign import (Randomisation, aggregate, flight_checks, judge,
                                              plan_runs, randomise, run_streams, wilson_interval)
from vioquad_drake.campaigns.executors import CampaignProgress
from vioquad_drake.cli import build_parser, main
from vioquad_drake.commands import mc
from vioquad_drake.config.loader import ScenarioError
from vioquad_drake.config.scenario import load_scenario
from vioquad_drake.core.paths import DIAGRAMS_DIR

from tests import campaign_fakes

GT = DIAGRAMS_DIR / "sim_landing_gt.yaml"


def values(overrides) -> dict:
    return {o.split("=", 1)[0]: yaml.safe_load(o.split("=", 1)[1]) for o in overrides}


def test_randomised_values_stay_in_their_ranges():
    base = load_scenario(GT)
    cfg = Randomisation()
    pads, speeds, headings = [], [], []
    for i in range(300):
        v = values(randomise(base, run_streams(7, i), cfg))
        x, y = v["vehicle.initial_position"]
        assert math.hypot(x, y) <= cfg.start_radius + 1e-4          # take-off point: origin
        px, py, pz = v["pad.position"]
        # Default search area x, y in [0, 4], less max(margin, half the pad) = 0.5 m.
        assert 0.5 - 1e-4 <= px <= 3.5 + 1e-4 and 0.5 - 1e-4 <= py <= 3.5 + 1e-4 and pz == 0
        assert math.hypot(px - x, py - y) >= 1.0 / math.sqrt(2) + 0.4 - 1e-3   # not under it
        assert -math.pi <= v["pad.yaw"] <= math.pi
        wx, wy, wz = v["vehicle.wind.mean"]
        assert math.hypot(wx, wy) <= cfg.wind_max + 1e-4 and wz == 0      # m/s, horizontal
        assert v["vehicle.wind.turbulence.intensity"] == "light"          # the default
        speeds.append(math.hypot(wx, wy))
        headings.append(math.atan2(wy, wx))
        pads.append((px, py))
    pads = np.array(pads)
    # Speeds uniform in [0, 5] m/s (mean 2.5), headings all round.
    assert abs(np.mean(speeds) - 2.5) < 0.25 and max(speeds) > 4.8
    assert np.histogram(headings, bins=4, range=(-math.pi, math.pi))[0].min() > 50
    # Spread over the area, not stuck in a corner.
    assert pads[:, 0].min() < 1.0 and pads[:, 0].max() > 3.0
    assert pads[:, 1].min() < 1.0 and pads[:, 1].max() > 3.0


def test_calm_campaigns_draw_no_turbulence():
    v = values(randomise(load_scenario(GT), run_streams(3, 0), Randomisation(
        wind_max=0.0, turbulence=("none",))))
    assert v["vehicle.wind.mean"] == [0, 0, 0]
    assert not any(k.startswith("vehicle.wind.turbulence") for k in v)
    flown = load_scenario(GT, [f"{k}={json.dumps(x)}" for k, x in v.items()])
    assert not flown.vehicle.wind.turbulence.enabled


def test_a_moving_pad_keeps_its_path_inside_the_area():
    moving = load_scenario(DIAGRAMS_DIR / "sim_landing_gt.yaml",
                           ["pad.motion.kind=line", "pad.motion.extent=1.0"])
    for i in range(100):
        px, py, _ = values(randomise(moving, run_streams(1, i), Randomisation()))["pad.position"]
        assert 1.5 - 1e-4 <= px <= 2.5 + 1e-4 and 1.5 - 1e-4 <= py <= 2.5 + 1e-4
    small = load_scenario(GT, ["search.x_range=[0, 0.8]"])
    with pytest.raises(ScenarioError, match="search area less a 0.5 m margin is empty"):
        randomise(small, run_streams(0, 0), Randomisation())


def test_quantities_are_drawn_from_independent_streams():
    # A smaller search area changes the pad draws only: start, wind and seed stay the same.
    wide = values(randomise(load_scenario(GT), run_streams(5, 0), Randomisation()))
    narrow = values(randomise(load_scenario(GT, ["search.x_range=[0, 1.5]"]), run_streams(5, 0),
                              Randomisation()))
    assert narrow["pad.position"][0] <= 1.0 + 1e-4 and narrow["pad.position"] != wide["pad.position"]
    for key in ("vehicle.initial_position", "vehicle.wind.mean",
                "vehicle.wind.turbulence.intensity", "seed"):
        assert narrow[key] == wide[key], key


def test_each_run_is_reproducible_from_seed_and_index(tmp_path):
    five = plan_runs(GT, 5, 42, Randomisation(), tmp_path, base_overrides=["pad.size=0.8"])
    three = plan_runs(GT, 3, 42, Randomisation(), tmp_path, base_overrides=["pad.size=0.8"])
    assert [s.overrides for s in three] == [s.overrides for s in five[:3]]
    assert len({tuple(s.overrides) for s in five}) == 5
    other = plan_runs(GT, 3, 43, Randomisation(), tmp_path)
    assert all(a.overrides != b.overrides for a, b in zip(three, other))
    spec = five[2]
    # The record's overrides are the run: the scenario they load carries every drawn value,
    # and --set values come last (they win over the randomised ones).
    assert spec.overrides[-1] == "pad.size=0.8"
    flown = load_scenario(spec.scenario, spec.overrides)
    v = values(spec.overrides)
    assert flown.seed == spec.seed == v["seed"] and flown.pad.size == 0.8
    assert flown.pad.position == pytest.approx(v["pad.position"])
    assert flown.vehicle.wind.mean == pytest.approx(v["vehicle.wind.mean"])
    assert flown.vehicle.wind.turbulence.intensity == "light"
    assert "vioquad sim" in spec.command() and "--set seed=" in spec.command()


GOOD = {"landed": True, "landing_error_m": 0.04, "touchdown_speed_mps": 0.3,
        "max_tilt_deg": 12.0, "touchdown_time_s": 30.0, "time_limit_s": 90.0,
        "lands_on_pad": True}


@pytest.mark.parametrize("change, reason", [
    ({}, None),
    ({"landed": False}, "not landed"),
    ({"landing_error_m": 0.101}, "landing error"),
    ({"landing_error_m": None}, "no landing error"),
    ({"touchdown_speed_mps": 0.51}, "touchdown speed"),
    ({"touchdown_speed_mps": None}, "no touchdown"),
    ({"max_tilt_deg": 45.5}, "tilt"),
    ({"touchdown_time_s": 90.5}, "time limit"),
    ({"landing_error_m": None, "lands_on_pad": False}, None),    # hover.yaml lands in place
])
def test_success_rule_of_issue_8(change, reason):
    success, reasons = judge({**GOOD, **change})
    assert success == (reason is None)
    assert reasons == ([] if reason is None else [reason])


def test_flight_checks_tilt_after_takeoff():
    t = np.arange(0, 5, 0.01)
    X = np.zeros((len(t), 13))
    X[:, 6] = 1.0
    tilt = np.radians(np.where(t < 1.0, 80.0, 10.0 + 20.0 * np.sin(np.pi * (t - 1) / 4)))
    axis = np.array([1.0, 1.0, 0.0]) / math.sqrt(2)          # about a horizontal axis
    X[:, 6] = np.cos(tilt / 2)
    X[:, 7:9] = np.sin(tilt / 2)[:, None] * axis[:2]
    X[:, 6:10] *= 3.0                                        # not unit: normalised first
    modes = np.where(t < 1.0, 0, 1)[:, None]                 # idle, then takeoff
    contact = ((t < 1.2) | (t > 4.0)).astype(float)[:, None]
    X[:, 2] = np.where(contact[:, 0] > 0.5, 0.0, 1.0)      # on the ground, else 1 m up
    checks = flight_checks({"true_state": (t, X), "mode": (t, modes),
                            "gear_contact": (t, contact)})
    assert checks["max_tilt_deg"] == pytest.approx(30.0, abs=0.01)   # 80 deg before take-off
    assert checks["touchdown_time_s"] == pytest.approx(4.01, abs=1e-9)


def test_aggregates_and_wilson_interval():
    recs = [{"key": f"r{i}", "status": "ok", "success": e <= 0.1, "reasons": [] if e <= 0.1
             else ["landing error"], "metrics": {"landing_error_m": e}}
            for i, e in enumerate([0.01, 0.02, 0.03, 0.2])]
    recs.append({"key": "r9", "status": "timeout", "success": False, "reasons": [],
                 "metrics": {}})
    agg = aggregate(recs)
    assert agg["runs"] == 5 and agg["completed"] == 4 and agg["errors"] == 1
    assert agg["success_rate"] == pytest.approx(3 / 5)
    assert agg["failure_reasons"] == {"landing error": 1, "timeout": 1}
    le = agg["landing_error_m"]
    assert le["n"] == 4 and le["mean"] == pytest.approx(0.065) and le["max"] == 0.2
    assert le["p95"] == pytest.approx(0.03 + 0.85 * 0.17)    # linear between the top two
    lo, hi = wilson_interval(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.2775, abs=1e-4)
    lo, hi = wilson_interval(10, 10)
    assert lo == pytest.approx(0.7225, abs=1e-4) and hi == 1.0


def test_progress_bar_counts_and_eta():
    out = io.StringIO()
    p = CampaignProgress(10, already_done=2, label="mc", stream=out)
    p.start -= 30.0                                  # 2 new runs took 30 s
    p.record({"key": "r2", "success": True, "status": "ok", "reasons": []})
    p.record({"key": "r3", "success": False, "status": "error", "reasons": []})
    line = out.getvalue().splitlines()[-1]
    assert "4/10" in line and "failed 1 (errors 1)" in line and "(r3: error)" in line
    assert "ETA 1:30" in line                         # 6 left at 15 s each


def args_for(tmp_path, *extra):
    return build_parser().parse_args(["mc", str(GT), "--runs", "4", "--jobs", "2",
                                      "--seed", "9", "--out", str(tmp_path), "--quiet", *extra])


def test_mc_command_with_an_injected_run(tmp_path, capsys):
    assert mc.run(args_for(tmp_path), run_fn=campaign_fakes.fake_run) == 0
    result = json.loads((tmp_path / "mc.json").read_text())
    runs = result["runs"]
    assert [r["key"] for r in runs] == ["r0000", "r0001", "r0002", "r0003"]
    expected = sum(campaign_fakes.expected_landing_error(r["overrides"]) <= 0.1 for r in runs)
    assert result["aggregates"]["successes"] == expected
    assert result["campaign"]["seed"] == 9 and result["timing"]["new_runs"] == 4
    table = (tmp_path / "mc.md").read_text()
    assert f"success {expected} / 4" in table and "| landing_error_m | 4 |" in table
    assert "| r0003 |" in table
    assert f"success {expected} / 4" in capsys.readouterr().out
    # Again: everything is in results.jsonl, nothing runs.
    assert mc.run(args_for(tmp_path), run_fn=campaign_fakes.raising_run) == 0
    again = json.loads((tmp_path / "mc.json").read_text())
    assert again["timing"]["new_runs"] == 0 and again["aggregates"] == result["aggregates"]


def test_one_campaign_at_a_time_per_directory(tmp_path):
    from vioquad_drake.campaigns.campaign import RESULTS_JSONL, ResultStore
    with ResultStore(tmp_path / RESULTS_JSONL).lock():
        with pytest.raises(ScenarioError, match="another campaign is running there"):
            mc.run(args_for(tmp_path), run_fn=campaign_fakes.fake_run)
    assert mc.run(args_for(tmp_path), run_fn=campaign_fakes.fake_run) == 0   # released


@pytest.mark.parametrize("argv, message", [
    (["--runs", "0"], "--runs: expected >= 1"),
    (["--address", "auto"], "--address: only with --backend ray"),
    (["--set", "pad.sise=1"], "key 'pad.sise': unknown key"),
    (["--pad-margin", "-1"], "pad_margin: expected >= 0"),
    (["--turbulence", "light,gusty"], "randomisation turbulence: expected some of"),
    (["--set", "vehicle.wind.constant=[1, 0, 0]"], "is no longer read"),
])
def test_mc_bad_input_is_one_clear_error(tmp_path, capsys, argv, message):
    assert main(["mc", str(GT), "--out", str(tmp_path / "o"), "--quiet", *argv]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "o" / "results.jsonl").exists()


def test_ray_backend_without_ray_says_how_to_install(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)          # import ray -> ImportError
    # Valid input, a package missing: a failed run (1), not a usage error (2).
    assert main(["mc", str(GT), "--out", str(tmp_path), "--backend", "ray", "--quiet"]) == 1
    assert "pip install '.[ray]'" in capsys.readouterr().err
