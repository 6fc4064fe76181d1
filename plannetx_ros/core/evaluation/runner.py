"""Closed-loop benchmark jobs: one (scenario, planner) run each, executed serially, in a process pool or as
Ray tasks, with per-job result files so that an interrupted benchmark resumes.

A job's result depends only on the scenario, the planner's name and the OcpConfig: each worker builds
every planner once (a module-level cache per process, or one Ray actor per worker) and
:func:`run_closed_loop` resets it before each scenario. So results do not depend on the number of
workers, on Ray, or on the order of the jobs (only the measured solve times differ).
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
import time
from pathlib import Path
from typing import Any, Callable, Iterable, Optional, Sequence

import numpy as np

from ..config import OcpConfig
from ..parallel import ray_session
from ..scenarios.scenario import Scenario
from ..types import PlanningProblem
from .metrics import RunTrace, run_metrics, timing_stats, trajectory_distance

_PLANNERS: dict[tuple[str, str], Any] = {}   # (planner name, OcpConfig hash) -> built planner (per process)


@dataclasses.dataclass(frozen=True)
class Job:
    """One closed-loop run: ``scenario`` x ``planner`` (a registered name) under ``cfg``."""

    scenario: Scenario
    planner: str
    cfg: OcpConfig

    @property
    def key(self) -> str:
        """File-name-safe id ``<planner>/<scenario name>``."""
        return f"{self.planner}/{_safe(self.scenario.name)}"


def _safe(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in name)


def _cfg_key(cfg: OcpConfig) -> str:
    return json.dumps(cfg.to_dict(), sort_keys=True)


def set_single_thread() -> None:
    """One thread per worker process for numpy/torch (the workers are the parallelism)."""
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover - torch is a requirement, but the MPC alone needs none
        pass


def build_planner(name: str, cfg: OcpConfig) -> Any:
    """The process's planner ``name`` for ``cfg`` (built on first use, then reused)."""
    key = (name, _cfg_key(cfg))
    if key not in _PLANNERS:
        from ..planners import make_planner

        _PLANNERS[key] = make_planner(name, cfg)
    return _PLANNERS[key]


def _clean(x: Any) -> Any:
    """JSON-ready: NaN/Inf floats -> None, numpy scalars -> Python."""
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, (np.floating, float)):
        f = float(x)
        return f if math.isfinite(f) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def _floats(arr: Any) -> list:
    return [None if not math.isfinite(v) else float(v) for v in np.asarray(arr, dtype=np.float64).tolist()]


def run_job(job: Job, planner: Any = None) -> dict[str, Any]:
    """Run one job; returns its record: scenario, kind, planner, the per-run metrics and the trace
    (t, s, v, a, j, gap, safety distance, lead s/v, speed limit, per-plan solve time, success, fallback)."""
    from ..sim.closed_loop import run_closed_loop

    planner = planner if planner is not None else build_planner(job.planner, job.cfg)
    res = run_closed_loop(job.scenario, planner, job.cfg)
    trace = RunTrace.from_sim(res)
    metrics = run_metrics(trace, job.cfg)
    ego = res.ego
    lead = trace.lead  # res.lead_states, checked (K+1, 3) by RunTrace
    return _clean({
        "scenario": job.scenario.name, "kind": job.scenario.kind, "planner": job.planner,
        "source": job.scenario.source, "metrics": metrics,
        "events": {k: res.count(k) for k in ("collision", "safety_distance", "speed_limit", "box", "lead_change",
                                             "v_negative", "planner_error")},
        "first_collision": next((e.detail for e in res.events if e.kind == "collision"), ""),
        "trace": {"t": _floats(res.t), "s": _floats(ego[:, 0]), "v": _floats(ego[:, 1]), "a": _floats(ego[:, 2]),
                  "j": _floats(ego[:, 3]), "gap": _floats(res.gaps), "safety_distance": _floats(res.safety_distances),
                  "lead_s": _floats(lead[:, 0]), "lead_v": _floats(lead[:, 1]),
                  "speed_limit": _floats(res.speed_limits),
                  "solve_time_s": _floats(trace.solve_time_s), "success": [bool(b) for b in trace.success],
                  "fallback": [bool(b) for b in trace.fallback]},
    })


def _worker_init() -> None:
    set_single_thread()


def _pool_job(job: Job) -> tuple[str, dict]:
    return job.key, run_job(job)


class JobStore:
    """Per-job result files under ``root/jobs/<planner>/<scenario>.json`` (written atomically)."""

    def __init__(self, root: Path) -> None:
        self.root = Path(root) / "jobs"

    def path(self, key: str) -> Path:
        return self.root / f"{key}.json"

    def has(self, key: str) -> bool:
        return self.path(key).is_file()

    def write(self, key: str, record: dict) -> None:
        p = self.path(key)
        p.parent.mkdir(parents=True, exist_ok=True)
        tmp = p.with_suffix(f".tmp{os.getpid()}")
        tmp.write_text(json.dumps(record, separators=(",", ":")), encoding="utf-8")
        os.replace(tmp, p)

    def read(self, key: str) -> dict:
        return json.loads(self.path(key).read_text(encoding="utf-8"))


def execute(jobs: Sequence[Job], store: JobStore, workers: int = 1, ray_address: Optional[str] = None,
            progress: Optional[Callable[[int], None]] = None) -> int:
    """Run the jobs whose result file is missing; returns how many ran. ``workers`` processes (1 = in
    this process), or Ray (``ray_address`` 'local' for ``ray.init(num_cpus=workers)``, else the cluster
    address) with ``workers`` actors. ``progress(n)`` is called with the number of jobs finished."""
    todo = [j for j in jobs if not store.has(j.key)]
    if progress:
        progress(len(jobs) - len(todo))
    if not todo:
        return 0
    if ray_address is not None:
        _execute_ray(todo, store, workers, ray_address, progress)
    elif workers <= 1:
        set_single_thread()
        for job in todo:
            store.write(job.key, run_job(job))
            if progress:
                progress(1)
    else:
        import concurrent.futures as cf
        import multiprocessing as mp

        # spawn: a forked child of a process that has loaded torch's thread pools can deadlock.
        with cf.ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"),
                                    initializer=_worker_init) as pool:
            futures = [pool.submit(_pool_job, job) for job in todo]
            try:
                for fut in cf.as_completed(futures):
                    key, record = fut.result()
                    store.write(key, record)
                    if progress:
                        progress(1)
            except BaseException:
                for f in futures:
                    f.cancel()
                raise
    return len(todo)


def _execute_ray(todo: Sequence[Job], store: JobStore, workers: int, address: str,
                 progress: Optional[Callable[[int], None]]) -> None:
    with ray_session(address, workers) as ray:
        from ray.util import ActorPool

        worker_cls = ray.remote(num_cpus=1)(_RayWorker)
        actors = [worker_cls.remote() for _ in range(max(1, workers))]
        pool = ActorPool(actors)
        for key, record in pool.map_unordered(lambda a, job: a.run.remote(job), list(todo)):
            store.write(key, record)
            if progress:
                progress(1)


class _RayWorker:
    """A Ray actor: builds each planner once (module cache of its process) and runs jobs."""

    def __init__(self) -> None:
        set_single_thread()

    def run(self, job: Job) -> tuple[str, dict]:
        return job.key, run_job(job)


# ------------------------------------------------------------------------------------------------ results
def distance_rows(records: Iterable[dict], reference: str) -> list[dict]:
    """Flat rows (scenario, kind, planner, metrics..., d_s, d_v, d_a against the reference's driven
    trajectory on the same scenario; None for the reference itself or where its run is missing)."""
    records = list(records)
    ref = {r["scenario"]: r for r in records if r["planner"] == reference}
    rows = []
    for r in records:
        row = {"scenario": r["scenario"], "kind": r["kind"], "planner": r["planner"], **r["metrics"],
               "d_s": None, "d_v": None, "d_a": None}
        if r["planner"] != reference and r["scenario"] in ref:
            a, b = ref[r["scenario"]]["trace"], r["trace"]
            d = trajectory_distance(np.array([a["s"], a["v"], a["a"]]).T, np.array([b["s"], b["v"], b["a"]]).T)
            row["d_s"], row["d_v"], row["d_a"] = d
        rows.append(row)
    return rows


def solve_times(records: Iterable[dict]) -> dict[str, np.ndarray]:
    """Planner -> all closed-loop per-plan solve times [s], pooled over its runs."""
    out: dict[str, list] = {}
    for r in records:
        out.setdefault(r["planner"], []).extend(t for t in r["trace"]["solve_time_s"] if t is not None)
    return {k: np.asarray(v) for k, v in out.items()}


# ------------------------------------------------------------------------------------------------ timing
def timing_pass(scenarios: Sequence[Scenario], planners: Sequence[str], cfg: OcpConfig, reference: str,
                instances: int = 200, reps: int = 20) -> dict[str, dict]:
    """Policy and planning time the paper's way on the closed-loop problems: ``instances`` problems the
    reference saw (5 per scenario, spread over its steps, from scenarios spread over the suite), each
    timed ``reps`` times, the minimum kept; median and 95 % quantile over problems [ms]. Policy time =
    ``first_control`` where a planner has it (the learned ones), else the whole plan. MPCs are built
    without warm start (independent problems). The planners take turns problem by problem, so all of
    them see the same machine state (its speed drifts 2x within minutes on a shared machine) and the
    ratios between them are side by side."""
    from ..planners import make_planner
    from ..sim.closed_loop import ClosedLoopSim

    set_single_thread()
    ref = make_planner(reference, cfg)
    problems: list[PlanningProblem] = []
    per = 5  # problems per scenario, evenly spread over its steps (not the start only)
    picks = np.unique(np.linspace(0, len(scenarios) - 1, max(1, int(math.ceil(instances / per)))).round().astype(int))
    for idx_sc in picks:
        sim = ClosedLoopSim(scenarios[int(idx_sc)], cfg)
        ref.reset()
        seen = []
        while not sim.done:
            prob = sim.observe().problem()
            seen.append(prob)
            sim.step(ref.plan(prob).controls[0])
        idx = np.linspace(0, len(seen) - 1, per + 2)[1:-1].round().astype(int)
        problems.extend(seen[i] for i in idx)
    problems = problems[:instances]

    def min_time(fn, arg) -> float:
        best = math.inf
        for _ in range(reps):
            t0 = time.perf_counter()
            fn(arg)
            best = min(best, time.perf_counter() - t0)
        return best

    built = {name: make_planner(name, cfg, warm_start=False) if name.startswith("mpc") else make_planner(name, cfg)
             for name in planners}
    firsts = {name: getattr(p, "first_control", None) for name, p in built.items()}
    plan_t: dict[str, list[float]] = {name: [] for name in built}
    pol_t: dict[str, list[float]] = {name: [] for name in built}
    for q in problems:
        for name, p in built.items():
            plan_t[name].append(min_time(p.plan, q))
            if firsts[name] is not None:
                pol_t[name].append(min_time(firsts[name], q))
    return {name: {"planning": timing_stats(plan_t[name]),
                   "policy": timing_stats(pol_t[name] if firsts[name] is not None else plan_t[name]),
                   "instances": len(problems), "reps": reps} for name in built}
