"""A campaign run into its directory, as `vioquad mc` and `vioquad sweep` do it: the settings
every run shares (`CampaignSettings`), the directory held by one campaign at a time with what
its DIR/results.jsonl already holds (`open_campaign`: a run recorded there is not run again, so
the same command resumes), the remaining runs on a backend with the campaign's timing, and the
result files: DIR/mc.json and DIR/mc.md, or DIR/sweep.json, DIR/sweep.md and the sweep plots."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import time
from pathlib import Path

from vioquad_drake.campaigns.campaign import (RESULTS_JSONL, Randomisation, ResultStore, aggregate,
                                              metrics_table, pending_specs, plan_runs, runs_table)
from vioquad_drake.campaigns.executors import make_backend, run_campaign, simulate_run

MC_JSON, MC_MD = "mc.json", "mc.md"
SWEEP_JSON, SWEEP_MD = "sweep.json", "sweep.md"


@dataclasses.dataclass(frozen=True)
class CampaignSettings:
    """What a campaign's record says it was: the scenario (as given), `runs` randomised runs
    (per sweep cell) drawn from `seed` with `randomisation`, `overrides` for every run (winning
    over the drawn values), the time limit per run, and where the runs go: `backend` ("local"
    or "ray"), `jobs` (None: every CPU) and a Ray cluster's `address`."""
    scenario: str
    runs: int
    seed: int
    randomisation: Randomisation
    overrides: tuple = ()
    timeout_s: float | None = None
    backend: str = "local"
    jobs: int | None = None
    address: str | None = None

    def config(self, kind: str) -> dict:
        """The "campaign" entry of mc.json / sweep.json."""
        from vioquad_drake.core.paths import ScenarioNotFound, find_scenario
        try:                  # a packaged scenario's name is recorded as the file it names
            scenario = str(find_scenario(self.scenario).resolve())
        except ScenarioNotFound:
            scenario = str(Path(self.scenario).resolve())
        return {"kind": kind, "scenario": scenario, "runs": self.runs,
                "seed": self.seed, "overrides": list(self.overrides),
                "randomisation": dataclasses.asdict(self.randomisation),
                "timeout_s": self.timeout_s}

    def plan(self, out_dir, cells=None) -> list:
        """The campaign's RunSpecs into `out_dir` (`cells`: a sweep's override lists)."""
        return plan_runs(self.scenario, self.runs, self.seed, self.randomisation, out_dir,
                         base_overrides=list(self.overrides), cells=cells,
                         timeout_s=self.timeout_s)

    def make_backend(self):
        """The backend the runs go to (ValueError for a bad choice, as executors says)."""
        return make_backend(self.backend, self.jobs, self.address)


class OpenCampaign:
    """A campaign directory this process holds: the specs, which of them its results.jsonl
    already has (`skipped`) and which are left (`todo`)."""

    def __init__(self, store: ResultStore, settings: CampaignSettings, specs,
                 retry_failed: bool):
        self.store, self.settings, self.specs = store, settings, list(specs)
        self.todo = pending_specs(self.specs, store.load(), retry_failed=retry_failed)
        self.skipped = len(self.specs) - len(self.todo)

    @property
    def results_path(self) -> Path:
        return self.store.path

    def stored_runs(self) -> int:
        """How many runs results.jsonl holds now (after an interruption: what a resume keeps)."""
        return len(self.store.load())

    def run(self, backend, run_fn=simulate_run, progress=None) -> tuple:
        """Run what is left; returns (the records of every spec, sorted by key; timing)."""
        start = time.perf_counter()
        new = run_campaign(self.todo, backend, run_fn, store=self.store, progress=progress)
        elapsed = time.perf_counter() - start
        records = self.store.load()
        keys = {s.key for s in self.specs}
        timing = {"backend": self.settings.backend, "jobs": self.settings.jobs,
                  "elapsed_s": elapsed, "new_runs": len(new),
                  "runs_per_minute": 60.0 * len(new) / elapsed if new and elapsed > 0 else None}
        return [records[k] for k in sorted(keys) if k in records], timing


@contextlib.contextmanager
def open_campaign(out_dir, settings: CampaignSettings, specs, retry_failed: bool = False):
    """Hold `out_dir` (ScenarioError if another campaign is running there) while the block runs
    the OpenCampaign. `retry_failed`: runs recorded as errors or time-outs are run again."""
    store = ResultStore(Path(out_dir) / RESULTS_JSONL)
    with store.lock():
        yield OpenCampaign(store, settings, specs, retry_failed)


def mc_title(settings: CampaignSettings) -> str:
    return (f"vioquad mc {Path(settings.scenario).name}: {settings.runs} runs, "
            f"seed {settings.seed}")


def write_mc_outputs(out_dir, settings: CampaignSettings, records, timing: dict) -> str:
    """mc.md (the metrics table, then one row per run) and mc.json (the campaign, aggregates,
    timing and every record); returns the metrics table."""
    out = Path(out_dir)
    agg = aggregate(records)
    table = metrics_table(agg, mc_title(settings))
    out.mkdir(parents=True, exist_ok=True)
    (out / MC_MD).write_text(table + "\n" + runs_table(records))
    (out / MC_JSON).write_text(json.dumps(
        {"campaign": settings.config("mc"), "aggregates": agg, "timing": timing,
         "runs": records}, indent=2) + "\n")
    return table


def sweep_cells(cells, records) -> list:
    """Each cell of the grid with its values, overrides and the aggregates of its runs."""
    by_cell = {}
    for r in records:
        by_cell.setdefault(r["cell"], []).append(r)
    return [{"cell": c, "values": values, "overrides": overrides,
             "aggregates": aggregate(by_cell.get(c, []))}
            for c, (values, overrides) in enumerate(cells)]


def write_sweep_outputs(out_dir, settings: CampaignSettings, params, cells, records,
                        timing: dict) -> tuple:
    """sweep.md (one row per cell), the sweep plots and sweep.json (the campaign with its
    params, the cells, timing and every record); returns (the titled table, the plots)."""
    from vioquad_drake.campaigns.sweep import plot_sweep, sweep_table  # matplotlib
    out = Path(out_dir)
    cell_results = sweep_cells(cells, records)
    out.mkdir(parents=True, exist_ok=True)
    table = sweep_table(params, cell_results)
    title = (f"## vioquad sweep {Path(settings.scenario).name}: {len(cells)} cells x "
             f"{settings.runs} runs, seed {settings.seed}\n\n")
    (out / SWEEP_MD).write_text(title + table)
    plots = plot_sweep(params, cell_results, out)
    config = settings.config("sweep")
    config["params"] = [{"key": k, "values": v} for k, v in params]
    (out / SWEEP_JSON).write_text(json.dumps(
        {"campaign": config, "cells": cell_results, "timing": timing, "runs": records},
        indent=2) + "\n")
    return title + table, plots
