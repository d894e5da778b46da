"""Executing a campaign's RunSpecs: on a local process pool (default) or as Ray tasks.

Every run goes through `execute(spec, run_fn)` in a worker process, which never raises: a run
that raises or passes its time limit comes back as a failed record with its error and seed, and
the campaign goes on. `run_fn(spec) -> metrics` is injectable (tests use cheap ones); the real
one, `simulate_run`, is `vioquad sim` without HTML or progress plus the run's own checks.
Workers live for the whole campaign, so each imports Drake once. Records stream to the caller's
`on_record` as they finish, in whatever order; tables sort them, so a campaign's results are
the same whichever backend ran it.

Time limits: the worker arms SIGALRM (the simulation returns to Python every few ms, so the
exception lands promptly); a worker that still does not answer HARD_KILL_GRACE_S later is
killed (Ray: `ray.cancel(force=True)`; local: the pool's processes, then the pool is rebuilt)
and the run recorded as timed out. A worker that dies (segfault, OOM) breaks the local pool
and every run in flight with it: each runs once more, alone, and is recorded as failed only if
it breaks the pool again (Ray: a task whose worker died gets one more attempt).
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import sys
import threading
import time
import traceback
from pathlib import Path

# Each worker is single-threaded in BLAS/OpenMP: J workers on J cores, and the same floating
# point in every worker whichever backend started it.
WORKER_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
HARD_KILL_GRACE_S = 30.0
MAX_ATTEMPTS = 2
POLL_S = 0.5


class RunTimeout(Exception):
    pass


@contextlib.contextmanager
def deadline(seconds):
    """Raise RunTimeout in this (main) thread after `seconds`; no-op without a limit."""
    if not seconds or threading.current_thread() is not threading.main_thread():
        yield
        return

    def on_alarm(signum, frame):
        raise RunTimeout(f"timed out after {seconds:g} s")

    previous = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, float(seconds))
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)


def simulate_run(spec) -> dict:
    """The real run: simulate the scenario with the spec's overrides into spec.run_dir."""
    from vioquad_drake.campaigns.campaign import run_metrics
    from vioquad_drake.config.scenario import load_scenario, scenario_from_text
    from vioquad_drake.outputs.thesis_figures import load_log
    from vioquad_drake.stack.simulate import simulate
    if spec.scenario_text:       # a cluster's workers need not share the driver's files
        scenario = scenario_from_text(spec.scenario_text, spec.overrides)
        if scenario.name == "unnamed":
            scenario.name = Path(spec.scenario).stem
    else:
        scenario = load_scenario(spec.scenario, spec.overrides)
    out = Path(spec.run_dir)
    summary = simulate(scenario, out, progress=False)
    return run_metrics(summary, load_log(out / "log.npz"), scenario)


def base_record(spec) -> dict:
    return {"key": spec.key, "index": spec.index, "cell": spec.cell, "seed": spec.seed,
            "scenario": spec.scenario, "overrides": list(spec.overrides),
            "run_dir": spec.run_dir, "command": spec.command(), "status": "error",
            "success": False, "reasons": [], "error": None, "metrics": {},
            "fault": spec.fault}


def _scalars(metrics: dict) -> dict:
    out = {}
    for k, v in metrics.items():
        if v is None or isinstance(v, (bool, int, float, str)):
            out[k] = float(v) if type(v).__module__ == "numpy" else v
        elif hasattr(v, "item") and getattr(v, "ndim", 1) == 0:
            out[k] = v.item()
    modes = metrics.get("modes")
    if modes:
        out["final_mode"] = modes[-1][1]
    return out


def execute(spec, run_fn) -> dict:
    """One run, in a worker; always returns its record."""
    from vioquad_drake.campaigns.campaign import judge
    start = time.perf_counter()
    record = base_record(spec)
    try:
        with deadline(spec.timeout_s):
            metrics = run_fn(spec)
        success, reasons = judge(metrics)
        record.update(status="ok", success=bool(success), reasons=reasons,
                      metrics=_scalars(metrics))
    except RunTimeout as e:
        record.update(status="timeout", error=str(e))
    except KeyboardInterrupt:
        raise
    except BaseException as e:   # SystemExit from a library, too: the campaign goes on
        tb = traceback.format_exception(type(e), e, e.__traceback__)
        record.update(status="error", error=f"{type(e).__name__}: {e}",
                      traceback="".join(tb[-6:]))
    record["wall_time_s"] = time.perf_counter() - start
    record["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    return record


def lost_record(spec, status: str, error: str, attempt: int) -> dict:
    """For a run whose worker never answered (killed, crashed)."""
    record = base_record(spec)
    record.update(status=status, error=error, attempt=attempt, wall_time_s=None)
    return record


# ---- progress ---------------------------------------------------------------------------------

def _hms(seconds) -> str:
    seconds = int(round(seconds))
    h, rem = divmod(seconds, 3600)
    m, s = divmod(rem, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


class CampaignProgress:
    """`label [#####.....] done/total  failed k (errors e)  elapsed  ETA` on stderr: failed
    is every run that did not succeed, errors those that raised or timed out; the ETA is from
    this session's finished runs (a resumed campaign's earlier ones took no time here)."""

    def __init__(self, total: int, already_done: int = 0, enabled: bool = True,
                 label: str = "mc", stream=None):
        self.total, self.done, self.failed, self.errors = total, already_done, 0, 0
        self.new = 0
        self.enabled, self.label = enabled, label
        self.stream = stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.start = time.perf_counter()
        self.last = 0.0

    def record(self, rec: dict):
        self.done += 1
        self.new += 1
        self.failed += 0 if rec.get("success") else 1
        self.errors += 0 if rec.get("status") == "ok" else 1
        self.show(force=True, line=rec)

    def text(self) -> str:
        elapsed = time.perf_counter() - self.start
        left = self.total - self.done
        eta = _hms(elapsed / self.new * left) if self.new and left else ("-" if left else "0:00")
        width = 24
        filled = int(width * self.done / self.total) if self.total else width
        return (f"{self.label} [{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total}"
                f"  failed {self.failed} (errors {self.errors})  elapsed {_hms(elapsed)}"
                f"  ETA {eta}")

    def show(self, force=False, line=None):
        now = time.perf_counter()
        if not self.enabled or (not force and now - self.last < 1.0):
            return
        self.last = now
        if self.tty:
            print("\r" + self.text(), end="", file=self.stream, flush=True)
        elif line is not None:
            what = "ok" if line.get("success") else (line.get("status") if line.get("status")
                                                     != "ok" else ", ".join(line["reasons"]))
            print(f"{self.text()}  ({line['key']}: {what})", file=self.stream, flush=True)

    def close(self):
        if self.enabled and self.tty:
            print(file=self.stream, flush=True)


# ---- local process pool -----------------------------------------------------------------------

def _worker_init(env: dict, preload: bool):
    os.environ.update(env)
    # Ctrl-C goes to the driver, which stops the pool: a worker must not record it as a failure.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if preload:   # pydrake and the diagram's modules, once per worker
        import importlib
        for name in ("vioquad_drake.stack.simulate", "vioquad_drake.stack.build"):
            importlib.import_module(name)


class LocalBackend:
    """A `concurrent.futures` process pool (spawned workers) with one run in flight each."""
    name = "local"

    def __init__(self, jobs: int, preload: bool = True):
        if jobs < 1:
            raise ValueError(f"--jobs: expected >= 1, got {jobs}")
        self.jobs, self.preload = jobs, preload

    def _pool(self):
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor
        env = dict(WORKER_ENV)
        if self.jobs > 1:
            # Parallel runs already fill the cores: one software-rasteriser thread each.
            env["LP_NUM_THREADS"] = "1"
        return ProcessPoolExecutor(max_workers=self.jobs,
                                   mp_context=multiprocessing.get_context("spawn"),
                                   initializer=_worker_init, initargs=(env, self.preload))

    @staticmethod
    def _kill(pool):
        for p in list(getattr(pool, "_processes", {}).values()):
            with contextlib.suppress(Exception):
                p.kill()

    def run(self, specs, run_fn, on_record, tick=lambda: None):
        from concurrent.futures import FIRST_COMPLETED, wait
        from concurrent.futures.process import BrokenProcessPool
        queue = list(specs)[::-1]
        attempts = {}
        inflight = {}          # future -> (spec, submitted at)
        timed_out = set()      # keys killed by the driver
        suspects = set()       # keys in flight when a worker died
        pool = self._pool()
        try:
            while queue or inflight:
                broken, pool_broken = [], False
                while queue and len(inflight) < self.jobs:
                    # A run that was in flight when a worker died runs again alone: if the
                    # pool breaks then, it was the cause.
                    if (queue[-1].key in suspects and inflight) or any(
                            s.key in suspects for s, _ in inflight.values()):
                        break
                    spec = queue.pop()
                    try:
                        fut = pool.submit(execute, spec, run_fn)
                    except BrokenProcessPool:     # broke since the last wait
                        queue.append(spec)
                        pool_broken = True
                        break
                    attempts[spec.key] = attempts.get(spec.key, 0) + 1
                    inflight[fut] = (spec, time.monotonic())
                done, _ = wait(list(inflight), timeout=POLL_S, return_when=FIRST_COMPLETED)
                for fut in done:
                    spec, _ = inflight.pop(fut)
                    try:
                        on_record(fut.result())
                    except BrokenProcessPool:
                        broken.append(spec)
                    except Exception as e:   # e.g. a result that did not pickle
                        on_record(lost_record(spec, "error", f"{type(e).__name__}: {e}",
                                              attempts[spec.key]))
                now = time.monotonic()
                overdue = [s for s, t0 in inflight.values() if s.timeout_s
                           and now - t0 > s.timeout_s + HARD_KILL_GRACE_S]
                if overdue:
                    timed_out.update(s.key for s in overdue)
                    self._kill(pool)
                if broken or pool_broken:
                    # The pool is gone: every run in flight failed with it.
                    broken += [s for s, _ in inflight.values()]
                    inflight.clear()
                    pool.shutdown(wait=False, cancel_futures=True)
                    pool = self._pool()
                    for spec in broken:
                        if spec.key in timed_out:
                            on_record(lost_record(spec, "timeout", "timed out (worker killed "
                                                  f"{HARD_KILL_GRACE_S:g} s past "
                                                  f"{spec.timeout_s:g} s)", attempts[spec.key]))
                        elif spec.key in suspects or attempts[spec.key] >= MAX_ATTEMPTS:
                            on_record(lost_record(spec, "error", "worker process died "
                                                  f"({attempts[spec.key]} attempts)",
                                                  attempts[spec.key]))
                        else:
                            suspects.add(spec.key)
                            queue.append(spec)
                tick()
        except BaseException:
            self._kill(pool)
            raise
        finally:
            pool.shutdown(wait=True, cancel_futures=True)


# ---- Ray ----------------------------------------------------------------------------------------

def import_ray():
    from vioquad_drake.core.errors import MissingDependencyError
    try:
        import ray
    except ImportError:
        raise MissingDependencyError("--backend ray: Ray is not installed; it is an optional "
                                     "extra: pip install '.[ray]'") from None
    return ray


def init_ray(address: str | None = None, num_cpus: int | None = None, env=None):
    """Connect to a cluster at `address`, or start a local instance with `num_cpus`.
    Returns True when this call started it (the caller shuts it down)."""
    ray = import_ray()
    if ray.is_initialized():
        return False
    runtime_env = {"env_vars": dict(WORKER_ENV, **(env or {}))}
    if address:
        ray.init(address=address, runtime_env=runtime_env, log_to_driver=False)
    else:
        ray.init(num_cpus=num_cpus, include_dashboard=False, runtime_env=runtime_env,
                 log_to_driver=False)
    return True


class RayBackend:
    """Each run one Ray task (1 CPU, no automatic retries: a failure is a result)."""
    name = "ray"

    def __init__(self, address: str | None = None, jobs: int | None = None):
        self.address, self.jobs = address, jobs

    def run(self, specs, run_fn, on_record, tick=lambda: None):
        ray = import_ray()
        started = init_ray(self.address, self.jobs)
        try:
            self._run(ray, specs, run_fn, on_record, tick)
        finally:
            if started:
                ray.shutdown()

    def _run(self, ray, specs, run_fn, on_record, tick):
        task = ray.remote(num_cpus=1, max_retries=0)(execute)
        cpus = int(ray.cluster_resources().get("CPU", 1))
        # Keep about one task per CPU in flight: submitted is then started, for the time limit.
        window = max(1, min(self.jobs or cpus, cpus))
        fn_ref = ray.put(run_fn)
        queue = list(specs)[::-1]
        attempts = {}
        inflight = {}      # ObjectRef -> (spec, submitted at)
        try:
            while queue or inflight:
                while queue and len(inflight) < window:
                    spec = queue.pop()
                    attempts[spec.key] = attempts.get(spec.key, 0) + 1
                    inflight[task.remote(spec, fn_ref)] = (spec, time.monotonic())
                done, _ = ray.wait(list(inflight), num_returns=1, timeout=POLL_S)
                for ref in done:
                    spec, _ = inflight.pop(ref)
                    try:
                        on_record(ray.get(ref))
                    except (ray.exceptions.WorkerCrashedError,
                            ray.exceptions.NodeDiedError,
                            ray.exceptions.LocalRayletDiedError) as e:
                        if attempts[spec.key] >= MAX_ATTEMPTS:
                            on_record(lost_record(spec, "error", f"worker died: {type(e).__name__}",
                                                  attempts[spec.key]))
                        else:
                            queue.append(spec)
                    except ray.exceptions.TaskCancelledError:
                        on_record(lost_record(spec, "timeout", "timed out (task cancelled "
                                              f"{HARD_KILL_GRACE_S:g} s past {spec.timeout_s:g} s)",
                                              attempts[spec.key]))
                    except Exception as e:
                        on_record(lost_record(spec, "error", f"{type(e).__name__}: "
                                              f"{str(e).splitlines()[0] if str(e) else ''}",
                                              attempts[spec.key]))
                now = time.monotonic()
                for ref, (spec, t0) in list(inflight.items()):
                    if spec.timeout_s and now - t0 > spec.timeout_s + HARD_KILL_GRACE_S:
                        ray.cancel(ref, force=True)
                tick()
        except BaseException:
            for ref in inflight:
                with contextlib.suppress(Exception):
                    ray.cancel(ref, force=True)
            raise


def make_backend(name: str, jobs: int | None, address: str | None = None,
                 preload: bool = True):
    """`jobs` None: every CPU (local: this machine's; Ray: the instance's or cluster's)."""
    if name == "local":
        if address:
            raise ValueError("--address: only with --backend ray")
        return LocalBackend(jobs or os.cpu_count() or 1, preload=preload)
    if name == "ray":
        import_ray()
        return RayBackend(address=address, jobs=jobs)
    raise ValueError(f"--backend: expected local or ray, got {name!r}")


def run_campaign(specs, backend, run_fn=simulate_run, store=None, progress=None) -> list:
    """Run `specs` on `backend`; each record goes to `store` (ResultStore) and `progress` as it
    finishes. Returns the new records."""
    records = []

    def on_record(rec):
        records.append(rec)
        if store is not None:
            store.append(rec)
        if progress is not None:
            progress.record(rec)

    if specs:
        backend.run(specs, run_fn, on_record, tick=(progress.show if progress else lambda: None))
    return records
