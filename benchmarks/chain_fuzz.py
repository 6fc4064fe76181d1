"""Fuzz the ``plannetx_safe`` chain with extreme but valid problems: it must never crash, never
return a non-finite plan, never accept a plan that breaks a hard row or the safety tolerance, and
answer within its time budget (plus the braking plan's own time).

    .venv/bin/python benchmarks/chain_fuzz.py [--n 3000] [--budget 0.1] [--seed 0]

Prints the stage counts, the wall time per plan (median, p95, max) and how many plans reported as a
success break a row (core/constraints.py:check_plan; must be 0).
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from plannetx_ros.core.config import OcpConfig
from plannetx_ros.core.constraints import check_plan
from plannetx_ros.core.planners import make_planner
from plannetx_ros.core.prediction import predict_lead
from plannetx_ros.core.types import PlanningProblem


def extreme_problem(rng: np.random.Generator, cfg: OcpConfig) -> PlanningProblem:
    """A problem with values at and far beyond the OCP's ranges (all finite, v >= 0)."""
    scale = 10.0 ** rng.uniform(0, 3)
    x0 = np.array([rng.uniform(-1e4, 1e4), rng.uniform(0, cfg.v_max * (1 + 2 * rng.uniform())),
                   rng.uniform(cfg.a_min, cfg.a_max) * scale ** 0.3, rng.uniform(cfg.j_min, cfg.j_max) * scale ** 0.3])
    lead = None
    if rng.uniform() < 0.8:
        lead = predict_lead(x0[0] + rng.uniform(-5.0, 300.0), rng.uniform(0, 2 * cfg.v_max),
                            rng.uniform(-10, 10), cfg.horizon, cfg.t_d, cfg.t_acc)
    v1, v2 = rng.uniform(0.5, 2 * cfg.v_max, size=2)
    sc = x0[0] + rng.uniform(-100, 300) if rng.uniform() < 0.5 else float("inf")
    return PlanningProblem(x0, lead, (v1, v2, sc))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=3000, help="problems (default 3000)")
    ap.add_argument("--budget", type=float, default=0.1, help="chain time budget [s] (default 0.1)")
    ap.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    args = ap.parse_args()
    cfg = OcpConfig()
    chain = make_planner("plannetx_safe", cfg, budget_s=args.budget)
    rng = np.random.default_rng(args.seed)
    times, stages, broken, accepted = [], {}, 0, 0
    for _ in range(args.n):
        p = extreme_problem(rng, cfg)
        t0 = time.perf_counter()
        plan = chain.plan(p)
        times.append(time.perf_counter() - t0)
        st = plan.status
        stage = st.solver_status.split("_")[0]
        stages[stage] = stages.get(stage, 0) + 1
        if not (np.all(np.isfinite(plan.states)) and np.all(np.isfinite(plan.controls))):
            raise SystemExit("non-finite plan")
        if st.success:
            accepted += 1
            broken += not check_plan(cfg, plan.states, p).ok()
    t = np.array(times) * 1e3
    print(f"{args.n} extreme problems, budget {args.budget * 1e3:.0f} ms: stages {stages}")
    print(f"wall per plan: median {np.median(t):.2f} ms, p95 {np.percentile(t, 95):.2f} ms, max {t.max():.1f} ms")
    print(f"plans with success=True: {accepted}, of which break a row beyond its tolerance: {broken}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
