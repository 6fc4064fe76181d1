"""Planning and policy time of several planners timed alternately, problem by problem, on the same inputs.

    .venv/bin/python benchmarks/interleaved_timing.py [--instances 1000] [--reps 20] [--seed 7] BACKEND[=CHECKPOINT] ...

`plannetx-ros bench planners` times one planner after another, so the machine's speed drift between
its passes shows up as a difference between planners. Here every problem is planned by each planner in
turn (``plan`` and ``first_control``, the minimum of ``--reps`` repetitions each), so all planners see
the same machine state; prints median and 95 % quantile over the problems [ms] (core/evaluation/metrics.py
``timing_stats``) and the machine-speed reference.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from plannetx_ros.core.config import OcpConfig
from plannetx_ros.core.evaluation.metrics import timing_stats
from plannetx_ros.core.planners import make_planner
from plannetx_ros.core.sampling import sample_problem


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("planners", nargs="+", help="BACKEND or BACKEND=CHECKPOINT (learned planners: with first_control)")
    ap.add_argument("--instances", type=int, default=1000, help="random inputs (default 1000)")
    ap.add_argument("--reps", type=int, default=20, help="repetitions per input, minimum kept (default 20)")
    ap.add_argument("--seed", type=int, default=7, help="seed of the inputs (default 7, as bench planners)")
    args = ap.parse_args()
    from plannetx_ros.commands._calib import describe, machine_speed

    print(describe(machine_speed()))
    cfg = OcpConfig()
    rng = np.random.default_rng(args.seed)
    problems = [sample_problem(rng, cfg)[0] for _ in range(args.instances)]
    planners = {}
    for spec in args.planners:
        name, _, path = spec.partition("=")
        planners[spec] = make_planner(name, cfg, **({"checkpoint": path} if path else {}))
    plan_t: dict[str, list[float]] = {k: [] for k in planners}
    first_t: dict[str, list[float]] = {k: [] for k in planners}
    for problem in problems:
        for spec, planner in planners.items():
            first = getattr(planner, "first_control", planner.plan)
            bp = bf = float("inf")
            for _ in range(args.reps):
                t0 = time.perf_counter()
                planner.plan(problem)
                t1 = time.perf_counter()
                first(problem)
                t2 = time.perf_counter()
                bp, bf = min(bp, t1 - t0), min(bf, t2 - t1)
            plan_t[spec].append(bp)
            first_t[spec].append(bf)
    for spec in planners:
        p, f = timing_stats(plan_t[spec]), timing_stats(first_t[spec])
        print(f"{spec}: planning median {p['median_ms']:.3f} p95 {p['p95_ms']:.3f} ms | policy median "
              f"{f['median_ms']:.4f} p95 {f['p95_ms']:.4f} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
