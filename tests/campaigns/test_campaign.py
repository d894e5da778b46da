"""Campaign machinery: backends, failures, resume, and local vs Ray on the same
seeds. Cheap injected run functions (campaign_fakes.py) except one real short landing flown
once on each backend."""

import json
import math
import os
from pathlib import Path

import pytest

from vioquad_drake.campaigns.campaign import (RESULTS_JSONL, Randomisation, ResultStore, aggregate,
                                              metrics_table, pending_specs, plan_runs, runs_table,
                                              table_view)
from vioquad_drake.campaigns.executors import (CampaignProgress, LocalBackend, RayBackend, init_ray,
                                               run_campaign)
from vioquad_drake.config.loader import ScenarioError
from vioquad_drake.core.paths import DIAGRAMS_DIR

from tests import campaign_fakes

GT = DIAGRAMS_DIR / "sim_landing_gt.yaml"
HOVER = DIAGRAMS_DIR / "hover.yaml"
CFG = Randomisation()
# A real landing on the pad in ~7 s of simulated time: the scripted mission from 0.4 m beside
# the pad (no rendering). Pinned start and pad (--set wins over the randomised values).
SHORT_LANDING = ["vehicle.initial_position=[3.6, 4.0]", "pad.position=[4.0, 4.0, 0.0]",
                 "mission.land_on=pad", "mission.takeoff_height=0.8", "mission.hover_time=0"]


def local(jobs=2):
    return LocalBackend(jobs, preload=False)


def campaign(tmp_path, n, run_fn, backend, seed=3, timeout=None, scenario=GT):
    specs = plan_runs(scenario, n, seed, CFG, tmp_path, timeout_s=timeout)
    store = ResultStore(tmp_path / RESULTS_JSONL)
    new = run_campaign(specs, backend, run_fn, store=store)
    return specs, new, store.load()


def test_fake_campaign_on_the_pool_matches_the_model(tmp_path):
    specs, new, stored = campaign(tmp_path, 6, campaign_fakes.fake_run, local())
    assert len(new) == 6 and sorted(stored) == [s.key for s in specs]
    for s in specs:
        rec = stored[s.key]
        assert rec["status"] == "ok" and rec["seed"] == s.seed
        error = campaign_fakes.expected_landing_error(s.overrides)
        assert rec["metrics"]["landing_error_m"] == pytest.approx(error)
        assert rec["success"] == (error <= 0.10)
    agg = aggregate(stored.values())
    k = sum(campaign_fakes.expected_landing_error(s.overrides) <= 0.10 for s in specs)
    assert agg["successes"] == k and agg["success_rate"] == pytest.approx(k / 6)


def test_a_raising_run_is_recorded_and_the_rest_finish(tmp_path):
    specs, _, stored = campaign(tmp_path, 4, campaign_fakes.raising_run, local())
    bad = stored["r0001"]
    assert bad["status"] == "error" and not bad["success"]
    assert "RuntimeError: simulated failure in run r0001" in bad["error"]
    assert bad["seed"] == specs[1].seed and bad["overrides"] == specs[1].overrides
    assert all(stored[k]["status"] == "ok" for k in ("r0000", "r0002", "r0003"))
    agg = aggregate(stored.values())
    assert agg["errors"] == 1 and agg["failure_reasons"]["error"] == 1


def test_a_run_past_its_time_limit_is_recorded_as_timed_out(tmp_path):
    _, _, stored = campaign(tmp_path, 3, campaign_fakes.sleeping_run, local(), timeout=1.0)
    assert stored["r0000"]["status"] == "timeout" and "timed out after 1 s" in stored["r0000"]["error"]
    assert stored["r0001"]["status"] == stored["r0002"]["status"] == "ok"


def test_a_dead_worker_fails_its_run_only(tmp_path):
    _, _, stored = campaign(tmp_path, 4, campaign_fakes.crashing_run, local())
    assert stored["r0002"]["status"] == "error"
    assert "worker process died (2 attempts)" in stored["r0002"]["error"]
    assert all(stored[k]["status"] == "ok" for k in ("r0000", "r0001", "r0003"))


class InterruptAfter(CampaignProgress):
    def __init__(self, n):
        super().__init__(total=99, enabled=False)
        self.n = n

    def record(self, rec):
        super().record(rec)
        if self.new >= self.n:
            raise KeyboardInterrupt


def test_an_interrupted_campaign_resumes_without_rerunning(tmp_path, monkeypatch):
    monkeypatch.setenv("CAMPAIGN_COUNT_DIR", str(tmp_path))
    specs = plan_runs(GT, 5, 11, CFG, tmp_path)
    store = ResultStore(tmp_path / RESULTS_JSONL)
    with pytest.raises(KeyboardInterrupt):
        run_campaign(specs, local(jobs=1), campaign_fakes.counting_run, store=store,
                     progress=InterruptAfter(2))
    done = store.load()
    assert len(done) == 2
    with open(store.path, "a") as f:       # a line torn by the interruption
        f.write('{"key": "r0004", "sta')
    for k in done:
        (tmp_path / k).unlink()
    todo = pending_specs(specs, store.load())
    assert sorted(s.key for s in todo) == sorted(set(s.key for s in specs) - set(done))
    run_campaign(todo, local(jobs=2), campaign_fakes.counting_run, store=store)
    ran = sorted(p.name for p in tmp_path.iterdir() if p.name.startswith("r0"))
    assert ran == sorted(s.key for s in todo)          # the finished ones were not run again
    assert sorted(store.load()) == [s.key for s in specs]
    # The same directory with another seed is another campaign: refused, not mixed.
    with pytest.raises(ScenarioError, match="recorded with other settings"):
        pending_specs(plan_runs(GT, 5, 12, CFG, tmp_path), store.load())


# ---- Ray --------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def ray_instance():
    ray = pytest.importorskip("ray", reason="Ray is the optional extra `pip install .[ray]`")
    if os.environ.get("VIOQUAD_TEST_RAY") != "1":
        # Ray 2.61's GCS, raylet and workers listen on every interface (not configurable), and
        # tests bind only to 127.0.0.1: the Ray tests run on request.
        pytest.skip("Ray's servers listen on all interfaces; set VIOQUAD_TEST_RAY=1 to run")
    # Workers must import tests.campaign_fakes: they inherit the environment of ray.init.
    old = os.environ.get("PYTHONPATH")
    os.environ["PYTHONPATH"] = os.pathsep.join(filter(None, [str(Path(__file__).parents[2]), old]))
    try:
        assert init_ray(num_cpus=2)
    finally:
        if old is None:
            del os.environ["PYTHONPATH"]
        else:
            os.environ["PYTHONPATH"] = old
    yield ray
    ray.shutdown()


def test_local_and_ray_give_identical_tables(tmp_path, ray_instance):
    _, _, on_pool = campaign(tmp_path / "local", 6, campaign_fakes.raising_run, local())
    _, _, on_ray = campaign(tmp_path / "ray", 6, campaign_fakes.raising_run, RayBackend(jobs=2))
    assert table_view(on_pool.values()) == table_view(on_ray.values())
    assert metrics_table(aggregate(on_pool.values())) == metrics_table(aggregate(on_ray.values()))
    assert runs_table(on_pool.values()) == runs_table(on_ray.values())
    assert on_ray["r0001"]["status"] == "error" and on_ray["r0001"]["seed"] == on_pool["r0001"]["seed"]
    # The wall-time fields are the runs' own and differ; the tables leave them out.
    assert {r["worker"] for r in on_ray.values()} != {r["worker"] for r in on_pool.values()}


def test_ray_records_a_timed_out_run(tmp_path, ray_instance):
    _, _, stored = campaign(tmp_path, 2, campaign_fakes.sleeping_run, RayBackend(jobs=2),
                            timeout=1.0)
    assert stored["r0000"]["status"] == "timeout" and stored["r0001"]["status"] == "ok"


def test_a_real_landing_is_the_same_on_both_backends(tmp_path, ray_instance):
    """The one real simulation of the campaign tests, flown once per backend."""
    from vioquad_drake.campaigns.executors import simulate_run
    records = []
    for name, backend in (("local", LocalBackend(1)), ("ray", RayBackend(jobs=1))):
        specs = plan_runs(HOVER, 1, 5, CFG, tmp_path / name, base_overrides=SHORT_LANDING)
        records.append(run_campaign(specs, backend, simulate_run)[0])
    a, b = records
    assert a["status"] == "ok", a.get("error")
    assert table_view([a]) == table_view([b])
    m = a["metrics"]
    # A scripted landing 0.4 m beside the pad: on it, softly, upright.
    assert a["success"] and m["landed"] and m["final_mode"] == "landed"
    assert m["landing_error_m"] < 0.05 and 0.1 < m["touchdown_speed_mps"] < 0.5
    assert m["max_tilt_deg"] < 20.0 and m["pad_in_view_fraction"] > 0.9
    run_dir = Path(a["run_dir"])
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["seed"] == a["seed"] and summary["landing_error_m"] == m["landing_error_m"]
    for name in ("log.npz", "flight.png", "image_plane.png", "pixel_distance.png"):
        assert (run_dir / name).is_file(), name
    assert not list(run_dir.glob("*.html"))
    # The record's randomised wind reached the simulation.
    assert any(o.startswith("vehicle.wind.mean=") for o in a["overrides"])
    assert math.isfinite(a["wall_time_s"])
