"""Fault campaigns (`vioquad mc --faults`): the draws inside their ranges, reproducible and
independent of the other draws, the overrides a scenario reads; the landed-safely and crash
outcomes and their rates, overall and per fault kind (cheap injected runs, no flight)."""

import json

import numpy as np
import pytest
import yaml

from vioquad_drake.campaigns.campaign import (Randomisation, aggregate, flight_checks,
                                              metrics_table, mode_at, plan_runs, runs_table)
from vioquad_drake.campaigns.fault_draws import (DEFAULT_KINDS, FaultRanges, draw_fault,
                                                 fault_overrides, fault_streams, kind_atoms)
from vioquad_drake.campaigns.outcomes import landing_outcome, outcome_aggregates
from vioquad_drake.cli import build_parser, main
from vioquad_drake.commands import mc
from vioquad_drake.commands import sweep as sweep_cmd
from vioquad_drake.config.loader import ScenarioError
from vioquad_drake.config.scenario import load_scenario, scenario_from_text
from vioquad_drake.core.paths import DIAGRAMS_DIR

from tests import campaign_fakes

GT = DIAGRAMS_DIR / "sim_landing_gt.yaml"
FAULTS = Randomisation(faults=FaultRanges())


def values(overrides) -> dict:
    return {o.split("=", 1)[0]: yaml.safe_load(o.split("=", 1)[1]) for o in overrides}


def test_fault_draws_stay_in_their_ranges():
    r = FaultRanges()
    kinds, gyro_dirs, accel_dirs, gyro, times, drops = [], [], [], [], [], []
    for seed in range(3):
        for i in range(200):
            f = draw_fault(fault_streams(seed, i), r)
            kinds.append(f["kind"])
            atoms = kind_atoms(f["kind"])
            v = values(fault_overrides(f))
            if "imu_bias_step" in atoms:
                assert 5.0 <= f["bias_time_s"] <= 20.0
                g, a = np.array(f["gyro_step_rad_s"]), np.array(f["accel_step_mps2"])
                assert np.linalg.norm(g) <= 0.03 + 1e-5 and np.linalg.norm(a) <= 0.15 + 1e-5
                assert f["gyro_step_norm"] == pytest.approx(np.linalg.norm(g))
                assert v["faults.imu_bias_step.gyro"] == pytest.approx(list(g), abs=1e-6)
                assert v["faults.imu_bias_step.accel"] == pytest.approx(list(a), abs=1e-6)
                assert v["faults.imu_bias_step.time"] == pytest.approx(f["bias_time_s"])
                gyro_dirs.append(g / np.linalg.norm(g))
                accel_dirs.append(a / np.linalg.norm(a))
                gyro.append(np.linalg.norm(g))
                times.append(f["bias_time_s"])
            else:
                assert not any(k.startswith("faults.imu_bias_step") for k in v)
            if "dropped_frames" in atoms:
                assert 0.0 <= f["dropped_frame_fraction"] <= 0.3
                assert 0.0 <= f["motion_blur_px"] <= 2.0 and 0.0 <= f["image_noise_std"] <= 3.0
                assert v["faults.dropped_frame_fraction"] == f["dropped_frame_fraction"]
                assert v["faults.motion_blur_px"] == f["motion_blur_px"]
                assert v["faults.image_noise_std"] == f["image_noise_std"]
                drops.append(f["dropped_frame_fraction"])
            else:
                assert "faults.dropped_frame_fraction" not in v
            if f["kind"] == "none":
                assert f == {"kind": "none"} and fault_overrides(f) == []
    # The four kinds, about equally often; directions all round; magnitudes over the range.
    counts = [kinds.count(k) for k in DEFAULT_KINDS]
    assert min(counts) > 110 and sum(counts) == 600
    for dirs in (np.array(gyro_dirs), np.array(accel_dirs)):
        assert np.linalg.norm(dirs.mean(axis=0)) < 0.15
        assert (dirs > 0.5).any(axis=0).all() and (dirs < -0.5).any(axis=0).all()
    assert abs(np.mean(gyro) - 0.015) < 0.003 and max(gyro) > 0.028
    assert min(times) < 6.0 and max(times) > 19.0 and max(drops) > 0.28


def test_fault_draws_are_reproducible_and_leave_the_other_draws_alone(tmp_path):
    five = plan_runs(GT, 5, 42, FAULTS, tmp_path, base_overrides=["pad.size=0.8"])
    three = plan_runs(GT, 3, 42, FAULTS, tmp_path, base_overrides=["pad.size=0.8"])
    assert [s.overrides for s in three] == [s.overrides for s in five[:3]]
    assert [s.fault for s in three] == [s.fault for s in five[:3]]
    plain = plan_runs(GT, 5, 42, Randomisation(), tmp_path, base_overrides=["pad.size=0.8"])
    for p, f in zip(plain, five):
        assert p.fault is None and f.fault is not None
        # Faults on: the same start, pad, wind and seed, the drawn faults before the --set.
        assert [o for o in f.overrides if not o.startswith("faults.")] == p.overrides
        assert f.overrides[-1] == "pad.size=0.8" and f.seed == p.seed
        assert f.overrides[len(p.overrides) - 1:-1] == fault_overrides(f.fault)
    # Narrower fault ranges change the fault sizes only, and the kinds not at all.
    narrow = plan_runs(GT, 5, 42, Randomisation(faults=FaultRanges(gyro_step=0.001)), tmp_path,
                       base_overrides=["pad.size=0.8"])
    assert [s.fault["kind"] for s in narrow] == [s.fault["kind"] for s in five]
    other = plan_runs(GT, 5, 43, FAULTS, tmp_path)
    assert [s.fault for s in other] != [s.fault for s in five]


def test_the_default_campaign_draws_what_it_drew_before(tmp_path):
    """Run 1 of seed 0, as drawn before fault campaigns existed (commit a9b4c4b)."""
    spec = plan_runs(GT, 2, 0, Randomisation(), tmp_path)[1]
    assert spec.fault is None
    assert spec.overrides == [
        "vehicle.initial_position=[0.2561, -0.1252]", "pad.position=[0.8723, 2.3849, 0]",
        "pad.yaw=-1.2068", "vehicle.wind.mean=[3.4113, -2.9211, 0]",
        "vehicle.wind.turbulence.intensity=light", "vehicle.wind.turbulence.w20=0.0",
        "vehicle.wind.turbulence.sigma=0.0", "seed=1610770571"]


def test_the_drawn_overrides_are_the_scenario_that_flies(tmp_path):
    specs = plan_runs(GT, 40, 1, Randomisation(faults=FaultRanges(
        kinds=("imu_bias_step+camera",))), tmp_path)
    text = GT.read_text()
    for s in specs[:5]:
        f = s.fault
        for flown in (load_scenario(s.scenario, s.overrides),
                      scenario_from_text(text, s.overrides)):
            step = flown.faults.imu_bias_step
            assert step.time == pytest.approx(f["bias_time_s"])
            assert step.gyro == pytest.approx(f["gyro_step_rad_s"], abs=1e-9)
            assert step.accel == pytest.approx(f["accel_step_mps2"], abs=1e-9)
            assert flown.faults.dropped_frame_fraction == pytest.approx(f["dropped_frame_fraction"])
            assert flown.faults.motion_blur_px == pytest.approx(f["motion_blur_px"])
            assert flown.faults.image_noise_std == pytest.approx(f["image_noise_std"])
            assert flown.seed == s.seed
        assert "--set 'faults.imu_bias_step.gyro=[" in s.command()   # quoted: it has spaces
    # No fault: the scenario's own faults (off).
    none = plan_runs(GT, 1, 1, Randomisation(faults=FaultRanges(kinds=("none",))), tmp_path)[0]
    assert none.fault == {"kind": "none"}
    assert load_scenario(none.scenario, none.overrides).faults.imu_bias_step.time < 0


@pytest.mark.parametrize("kwargs, message", [
    ({"kinds": ()}, "faults kinds: expected at least one"),
    ({"kinds": ("gps",)}, "fault kind 'gps': 'gps' is not one of"),
    ({"kinds": ("camera+motion_blur",)}, "motion_blur given twice"),
    ({"bias_time": (20.0, 5.0)}, "faults bias_time: expected 0 <= t0 <= t1"),
    ({"bias_time": -1.0}, "faults bias_time"),
    ({"gyro_step": -0.01}, "faults gyro_step: expected 0 <= lo <= hi"),
    ({"dropped_frames": 1.5}, "faults dropped_frames: expected 0 <= lo <= hi <= 1"),
    ({"accel_step": "big"}, "faults accel_step: expected a number or"),
])
def test_bad_fault_ranges_name_the_field(kwargs, message):
    with pytest.raises(ValueError, match=message):
        FaultRanges(**kwargs)


def test_a_single_number_is_up_to_for_sizes_and_exactly_for_the_time():
    r = FaultRanges(kinds="imu_bias_step", bias_time=12, gyro_step=0.01)
    assert r.kinds == ("imu_bias_step",) and r.bias_time == (12.0, 12.0)
    assert r.gyro_step == (0.0, 0.01) and r.accel_step == (0.0, 0.15)


# ---- outcomes ---------------------------------------------------------------------------------

SAFE = {"landed": True, "landing_error_m": 0.03, "touchdown_speed_mps": 0.3,
        "touchdown_tilt_deg": 4.0, "max_tilt_deg": 12.0, "touchdown_time_s": 30.0,
        "time_limit_s": 90.0, "lands_on_pad": True, "on_ground_at_end": True,
        "final_tilt_deg": 1.0, "touchdown_mode": "landing"}


def record(key, change=None, status="ok", fault=None):
    from vioquad_drake.campaigns.campaign import judge
    m = {**SAFE, **(change or {})}
    success, reasons = judge(m)
    return {"key": key, "seed": 0, "status": status, "success": success and status == "ok",
            "reasons": reasons if status == "ok" else [], "metrics": m if status == "ok" else {},
            "fault": fault, "error": None if status == "ok" else "x"}


@pytest.mark.parametrize("change, status, outcome, success", [
    ({}, "ok", "landed safely", True),
    # Off the pad (e.g. landed in place after an abort), softly and upright: safe, no success.
    ({"landing_error_m": 1.2, "landed": False, "touchdown_mode": "abort_land"}, "ok",
     "landed safely", False),
    ({"touchdown_speed_mps": 2.0}, "ok", "crash", False),
    ({"touchdown_speed_mps": 0.7}, "ok", "hard landing", False),
    ({"touchdown_tilt_deg": 40.0}, "ok", "hard landing", True),
    ({"touchdown_tilt_deg": 65.0}, "ok", "crash", True),
    ({"final_tilt_deg": 85.0}, "ok", "crash", True),          # tipped over after contact
    ({"max_tilt_deg": 120.0}, "ok", "crash", False),          # flipped in flight
    ({"touchdown_mode": "search", "touchdown_speed_mps": 0.2}, "ok", "crash", True),
    ({"on_ground_at_end": False}, "ok", "hard landing", True),   # bounced, still in the air
    ({"touchdown_time_s": None, "touchdown_speed_mps": None, "touchdown_tilt_deg": None,
      "landed": False}, "ok", "no touchdown", False),
    ({}, "timeout", "timeout", False),
    ({}, "error", "error", False),
])
def test_outcome_of_a_run(change, status, outcome, success):
    r = record("r0", change, status)
    assert landing_outcome(r) == outcome
    if status == "ok":
        from vioquad_drake.campaigns.campaign import judge
        assert judge(r["metrics"])[0] == success


def test_records_without_the_end_state_fall_back_to_landed():
    m = {k: v for k, v in SAFE.items() if k not in ("on_ground_at_end", "final_tilt_deg",
                                                    "touchdown_mode")}
    assert landing_outcome({"status": "ok", "metrics": m}) == "landed safely"
    assert landing_outcome({"status": "ok", "metrics": {**m, "landed": False}}) == "hard landing"
    assert landing_outcome({"status": "ok", "metrics": {**m, "touchdown_tilt_deg": None}}) \
        == "hard landing"


def test_rates_over_hand_made_runs_and_per_fault_kind():
    bias = {"kind": "imu_bias_step", "bias_time_s": 8.0, "gyro_step_rad_s": [0.02, 0, 0],
            "gyro_step_norm": 0.02, "accel_step_mps2": [0, 0.1, 0], "accel_step_norm": 0.1}
    none = {"kind": "none"}
    recs = [record("r0", fault=none),                                            # success
            record("r1", {"landing_error_m": 1.0}, fault=none),                  # safe, off pad
            record("r2", {"touchdown_speed_mps": 2.0}, fault=bias),              # crash
            record("r3", {"touchdown_time_s": None, "touchdown_speed_mps": None,
                          "touchdown_tilt_deg": None, "landed": False}, fault=bias),  # in the air
            record("r4", status="timeout", fault=bias)]
    agg = aggregate(recs)
    assert agg["runs"] == 5 and agg["successes"] == 1
    assert agg["landed_safely"] == 2 and agg["landed_safely_rate"] == pytest.approx(0.4)
    assert agg["crashes"] == 1 and agg["crash_rate"] == pytest.approx(0.2)
    assert agg["outcomes"] == {"landed safely": 2, "crash": 1, "no touchdown": 1, "timeout": 1}
    lo, hi = agg["landed_safely_rate_ci95"]
    assert lo < 0.4 < hi
    by = agg["by_fault"]
    assert by["none"]["runs"] == 2 and by["none"]["success_rate"] == 0.5
    assert by["none"]["landed_safely_rate"] == 1.0 and by["none"]["crash_rate"] == 0.0
    assert by["imu_bias_step"]["runs"] == 3 and by["imu_bias_step"]["crashes"] == 1
    assert by["imu_bias_step"]["landed_safely"] == 0
    table = metrics_table(agg)
    assert "landed safely 2 / 5 = 40.0 %" in table and "crash 1 / 5 = 20.0 %" in table
    assert "other outcomes: no touchdown 1, timeout 1" in table
    assert agg["crash_reasons"] == {"hard impact": 1} and "crashes: hard impact 1" in table
    assert "| none | 2 | 50.0 | 100.0 | 0.0 | 0 |" in table
    assert "| imu_bias_step | 3 | 0.0 | 0.0 | 33.3 | 1 |" in table
    rows = runs_table(recs)
    assert "| r2 | 0 | ok | no | crash |" in rows
    assert "imu_bias_step t 8.0 s, gyro 0.020 rad/s, accel 0.100 m/s^2" in rows
    # Without fault draws: no per-kind table and no fault column.
    plain = [dict(r, fault=None) for r in recs]
    assert "by_fault" not in outcome_aggregates(plain)
    assert "| fault |" not in metrics_table(aggregate(plain)) + runs_table(plain)


def test_flight_checks_give_how_the_flight_ended_and_the_touchdown_mode():
    t = np.arange(0, 5, 0.01)
    X = np.zeros((len(t), 13))
    tilt = np.radians(np.where(t < 4.5, 5.0, 70.0))           # on its side at the end
    X[:, 6], X[:, 7] = np.cos(tilt / 2), np.sin(tilt / 2)
    modes = np.where(t < 1.0, 0, 1)[:, None]
    contact = ((t < 1.2) | (t > 4.0)).astype(float)[:, None]
    X[:, 2] = np.where(contact[:, 0] > 0.5, 0.0, 1.0)
    checks = flight_checks({"true_state": (t, X), "mode": (t, modes),
                            "gear_contact": (t, contact)})
    assert checks["on_ground_at_end"] is True
    assert checks["final_tilt_deg"] == pytest.approx(70.0, abs=1e-6)
    changes = [[0.0, "idle"], [1.0, "takeoff"], [3.0, "search"], [20.0, "landing"],
               [31.0, "landed"]]
    assert mode_at(changes, 30.0) == "landing" and mode_at(changes, 20.0) == "landing"
    assert mode_at(changes, 5.0) == "search" and mode_at([], 5.0) is None


# ---- the commands -----------------------------------------------------------------------------

def test_mc_with_faults_reports_the_rates_per_kind(tmp_path):
    args = build_parser().parse_args(
        ["mc", str(GT), "--runs", "12", "--jobs", "2", "--seed", "5", "--out", str(tmp_path),
         "--quiet", "--faults", "none,imu_bias_step", "--gyro-step", "0.01,0.03",
         "--bias-time", "10"])
    assert mc.run(args, run_fn=campaign_fakes.faulty_run) == 0
    result = json.loads((tmp_path / "mc.json").read_text())
    faults = result["campaign"]["randomisation"]["faults"]
    assert faults["kinds"] == ["none", "imu_bias_step"] and faults["gyro_step"] == [0.01, 0.03]
    runs = result["runs"]
    expect = {"none": [0, 0, 0], "imu_bias_step": [0, 0, 0]}   # runs, safe, crash
    for r in runs:
        kind = r["fault"]["kind"]
        v = campaign_fakes.expected_touchdown_speed(r["overrides"])
        expect[kind][0] += 1
        expect[kind][1] += v <= 0.5
        expect[kind][2] += v > 1.0
        if kind == "imu_bias_step":
            assert r["fault"]["bias_time_s"] == 10.0
            assert 0.01 - 1e-5 <= r["fault"]["gyro_step_norm"] <= 0.03 + 1e-5
            assert "faults.imu_bias_step.time=10" in r["overrides"]
        else:
            assert not any(o.startswith("faults.") for o in r["overrides"])
    assert expect["none"][0] and expect["imu_bias_step"][0]
    by = result["aggregates"]["by_fault"]
    for kind, (n, safe, crash) in expect.items():
        assert (by[kind]["runs"], by[kind]["landed_safely"], by[kind]["crashes"]) == (n, safe,
                                                                                      crash)
    assert by["none"]["landed_safely_rate"] == 1.0           # 0.3 m/s without a fault
    # 0.01..0.03 rad/s: 0.7..1.5 m/s, never safe; a crash above 0.0175.
    assert by["imu_bias_step"]["landed_safely"] == 0 and by["imu_bias_step"]["crashes"] >= 1
    agg = result["aggregates"]
    assert agg["crashes"] == expect["imu_bias_step"][2]
    table = (tmp_path / "mc.md").read_text()
    assert f"crash {agg['crashes']} / 12" in table and "| fault | runs |" in table
    assert "| imu_bias_step |" in table and "imu_bias_step t 10.0 s" in table


def test_a_sweep_over_fault_kinds_draws_the_same_sizes_in_every_cell(tmp_path):
    args = build_parser().parse_args(
        ["sweep", str(GT), "--param", "randomisation.faults.kinds=none,imu_bias_step,camera",
         "--runs", "3", "--jobs", "1", "--seed", "2", "--out", str(tmp_path), "--quiet"])
    assert sweep_cmd.run(args, run_fn=campaign_fakes.faulty_run) == 0
    result = json.loads((tmp_path / "sweep.json").read_text())
    by_index = {}
    for r in result["runs"]:
        assert r["fault"]["kind"] == ["none", "imu_bias_step", "camera"][r["cell"]]
        by_index.setdefault(r["index"], []).append(r)
    for rs in by_index.values():
        plain = {tuple(o for o in r["overrides"] if not o.startswith("faults.")) for r in rs}
        assert len(plain) == 1                     # start, pad, wind, seed: the same
    table = (tmp_path / "sweep.md").read_text()
    assert "| randomisation.faults.kinds | runs | success % | landed safely % | crash % |" in table
    bias = result["cells"][1]["aggregates"]
    assert bias["crashes"] == sum(campaign_fakes.expected_touchdown_speed(r["overrides"]) > 1.0
                                  for r in result["runs"] if r["cell"] == 1)
    assert result["cells"][0]["aggregates"]["landed_safely_rate"] == 1.0


def test_a_sweep_over_a_fault_range_and_a_bad_one():
    from vioquad_drake.campaigns.campaign import randomisation_overrides
    cfg, rest = randomisation_overrides(Randomisation(), ["randomisation.faults.gyro_step=0.01",
                                                          "planner.fov=true"])
    assert cfg.faults.gyro_step == (0.0, 0.01) and cfg.faults.kinds == DEFAULT_KINDS
    assert rest == ["planner.fov=true"]
    with pytest.raises(ScenarioError, match="randomisation.faults.gyro: not a fault range"):
        randomisation_overrides(Randomisation(), ["randomisation.faults.gyro=0.01"])
    with pytest.raises(ScenarioError, match="faults gyro_step: expected 0 <= lo"):
        randomisation_overrides(Randomisation(), ["randomisation.faults.gyro_step=-1"])


@pytest.mark.parametrize("argv, message", [
    (["--gyro-step", "0.01"], "--gyro-step: only with --faults"),
    (["--faults", "imu_bias_step,gps"], "--faults: fault kind 'gps'"),
    (["--faults", "camera", "--dropped-frames", "1.5"],
     "--dropped-frames: faults dropped_frames: expected 0 <= lo <= hi <= 1"),
    (["--faults", "camera", "--motion-blur", "a,b"], "--motion-blur 'a,b': expected a number"),
    (["--faults", "imu_bias_step", "--bias-time", "20,5"], "--bias-time: faults bias_time"),
])
def test_bad_fault_flags_are_one_clear_error(tmp_path, capsys, argv, message):
    assert main(["mc", str(GT), "--out", str(tmp_path / "o"), "--quiet", *argv]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "o" / "results.jsonl").exists()

