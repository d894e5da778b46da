"""Campaign throughput: runs per minute of `vioquad mc` on the local process pool
and on a local Ray instance (2 workers each, the same runs), Ray's start-up, and the per-run
dispatch overhead of each backend measured with runs that do nothing. The runs are
diagrams/hover.yaml (13.75 s simulated, no rendering). Then the default scenario
(diagrams/sim_landing.yaml) with rendered and with measurement-level sensors
(`sensors.model`), the same draws, 2 jobs: runs per minute, CPU seconds per run (the workers'
own, which load on a shared machine inflates less than wall time) and their ratios. The
machine is shared: the load average before and after is reported with the figures."""

import os
import resource
import tempfile
import time
from pathlib import Path

from vioquad_drake.core.paths import DIAGRAMS_DIR

GOOD = {"landed": True, "landing_error_m": 0.0, "touchdown_speed_mps": 0.3,
        "max_tilt_deg": 0.0, "touchdown_time_s": 1.0, "time_limit_s": 10.0, "lands_on_pad": True}


def noop_run(spec) -> dict:
    """A run that does nothing: what remains is the backend's own cost."""
    return dict(GOOD)


def _timed_campaign(backend, specs, run_fn) -> float:
    from vioquad_drake.campaigns.executors import run_campaign
    start = time.perf_counter()
    records = run_campaign(specs, backend, run_fn)
    elapsed = time.perf_counter() - start
    bad = [r for r in records if r["status"] != "ok"]
    if bad:
        print(f"  campaign bench: {len(bad)} runs failed: {bad[0].get('error')}")
    return elapsed


def run(results: dict, args):
    from vioquad_drake.campaigns.campaign import Randomisation, plan_runs
    from vioquad_drake.campaigns.executors import LocalBackend, RayBackend, simulate_run
    jobs = 2
    n_real = 4 if args.quick else 8
    n_noop = 40 if args.quick else 100
    out = {"jobs": jobs, "runs": n_real, "scenario": "hover.yaml",
           "load_avg_before": os.getloadavg()[0]}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        hover = DIAGRAMS_DIR / "hover.yaml"
        specs = lambda name, n: plan_runs(hover, n, 0, Randomisation(), tmp / name)  # noqa: E731
        local = LocalBackend(jobs)
        t_local = _timed_campaign(local, specs("local", n_real), simulate_run)
        t_local_noop = _timed_campaign(LocalBackend(jobs, preload=False),
                                       specs("local_noop", n_noop), noop_run)
        out["local"] = {"elapsed_s": t_local, "runs_per_minute": 60.0 * n_real / t_local,
                        "dispatch_ms_per_run": 1e3 * t_local_noop / n_noop}
        try:
            import ray
        except ImportError:
            ray = None
            print("campaign: Ray not installed (pip install '.[ray]'): local backend only")
        if ray is not None:
            from vioquad_drake.campaigns.executors import init_ray
            start = time.perf_counter()
            init_ray(num_cpus=jobs)
            out["ray_start_s"] = time.perf_counter() - start
            try:
                t_ray = _timed_campaign(RayBackend(jobs=jobs), specs("ray", n_real), simulate_run)
                t_ray_noop = _timed_campaign(RayBackend(jobs=jobs), specs("ray_noop", n_noop),
                                             noop_run)
            finally:
                ray.shutdown()
            out["ray"] = {"elapsed_s": t_ray, "runs_per_minute": 60.0 * n_real / t_ray,
                          "dispatch_ms_per_run": 1e3 * t_ray_noop / n_noop}
            out["ray_overhead_s_per_run"] = (t_ray - t_local) * jobs / n_real
        out["sensor_models"] = sensor_models(tmp, 2 if args.quick else 4, jobs)
    out["load_avg_after"] = os.getloadavg()[0]
    results["campaign"] = out
    for name in ("local", "ray"):
        if name in out:
            b = out[name]
            print(f"campaign {name:5s} {b['runs_per_minute']:8.2f} runs/min   "
                  f"({n_real} hover runs, {jobs} jobs, {b['elapsed_s']:.1f} s; dispatch "
                  f"{b['dispatch_ms_per_run']:.1f} ms/run)")
    if "ray" in out:
        print(f"campaign ray start-up {out['ray_start_s']:.1f} s; overhead per run vs local "
              f"{out['ray_overhead_s_per_run']:+.2f} s (worker time)")
    m = out["sensor_models"]
    for name in ("rendered", "measurement"):
        print(f"campaign sim_landing {name:11s} {m[name]['runs_per_minute']:7.2f} runs/min, "
              f"{m[name]['cpu_s_per_run']:6.1f} CPU-s/run ({m['runs']} runs, {jobs} jobs)")
    print(f"campaign measurement/rendered: {m['speedup_runs_per_minute']:.1f}x runs/min, "
          f"{m['speedup_cpu']:.1f}x CPU per run")
    print(f"campaign load average {out['load_avg_before']:.1f} -> {out['load_avg_after']:.1f} "
          f"on {os.cpu_count()} cores")


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def sensor_models(tmp: Path, runs: int, jobs: int) -> dict:
    """The default scenario's campaign with rendered and with measurement-level sensors: the
    same `runs` draws each, on the local pool (whose workers exit at its end, so their CPU
    time is counted)."""
    from vioquad_drake.campaigns.campaign import Randomisation, plan_runs
    from vioquad_drake.campaigns.executors import LocalBackend, simulate_run
    out = {"runs": runs, "scenario": "sim_landing.yaml"}
    for name in ("rendered", "measurement"):
        specs = plan_runs(DIAGRAMS_DIR / "sim_landing.yaml", runs, 0, Randomisation(),
                          tmp / f"sim_landing_{name}", base_overrides=[f"sensors.model={name}"])
        cpu = _children_cpu_s()
        elapsed = _timed_campaign(LocalBackend(jobs), specs, simulate_run)
        out[name] = {"elapsed_s": elapsed, "runs_per_minute": 60.0 * runs / elapsed,
                     "cpu_s_per_run": (_children_cpu_s() - cpu) / runs}
    out["speedup_runs_per_minute"] = (out["measurement"]["runs_per_minute"]
                                      / out["rendered"]["runs_per_minute"])
    out["speedup_cpu"] = out["rendered"]["cpu_s_per_run"] / out["measurement"]["cpu_s_per_run"]
    return out
