"""What a start from the learned plan buys the MPC: IPM iterations and solve time, cold / shifted / learned.

    .venv/bin/python benchmarks/warm_start.py [--scenarios 1540] [--commonroad ../shared/data/commonroad]
        [--sample 2000] [--timed 400] [--reps 10] [--chain-timing 200] [--out out/warm_start.json]

Problems the closed loop visits, in two sets:

- ``chain``: the problems of ``plannetx_safe``'s closed loop (budget 0, deterministic) where the learned
  plan fails the plan check, i.e. where the chain calls the MPC;
- ``mpc_loop``: a sample of all problems of the MPC's own closed loop (every one of them has the
  shifted previous solution).

Over the first ``--scenarios`` scenarios of the synthetic suite and the CommonRoad files. Each problem is
planned by the MPC (canonical form, as the chain plans it) from three starts: ``cold`` (no memory),
``shifted`` (the previous MPC step's solution shifted by one stage: the MPC of the previous problem is
solved first; only where that step's planned state 1 is this problem's start, as in closed loop) and
``learned`` (``MpcPlanner.plan(problem, guess=learned plan)``: its controls as the primal start and its
crossing stage as the branch-and-bound's seed). IPM iterations are counted on every problem
(deterministic); times are the minimum over ``--reps`` repetitions on the first ``--timed`` problems of
each set. Every warm-started plan is compared with the cold one (objective, states): the branch-and-bound
is global, a start may change iterations and time only.

The chain's own overhead on the first ``--timed`` problems: on accepted plans the chain less the bare
learned planner; on MPC calls the chain with its default budget (the MPC's time limit checked in C
before each convex solve) less the chain without a budget (budget 0).

``--chain-timing K``: also the benchmark's timing pass (``core.evaluation.runner.timing_pass``, the one
``plannetx-ros benchmark`` runs: K closed-loop problems of the MPC, min over 20 repetitions) for
``mpc``, ``plannetx`` and ``plannetx_safe`` side by side on the synthetic suite.

Prints the machine-speed reference first and a table; ``--out`` writes the figures as JSON (refuses an
existing file unless ``--overwrite``).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from functools import partial
from pathlib import Path
from typing import Any, Optional

import numpy as np

from plannetx_ros.commands._calib import describe, machine_speed
from plannetx_ros.core.canonical import canonical_problem
from plannetx_ros.core.config import OcpConfig
from plannetx_ros.core.evaluation.runner import set_single_thread, timing_pass
from plannetx_ros.core.planners import make_planner
from plannetx_ros.core.scenarios.commonroad import load_commonroad
from plannetx_ros.core.scenarios.synthetic import synthetic_suite
from plannetx_ros.core.sim.closed_loop import run_closed_loop
from plannetx_ros.core.types import Plan, PlanningProblem

STARTS = ("cold", "shifted", "learned")


class _Recorder:
    """A planner that records every problem it is asked and the stage that answered (public Planner seam)."""

    def __init__(self, inner: Any) -> None:
        self.inner, self.name, self.config = inner, inner.name, inner.config
        self.trace: list[tuple[PlanningProblem, str]] = []

    def reset(self) -> None:
        self.inner.reset()

    def plan(self, problem: PlanningProblem) -> Plan:
        plan = self.inner.plan(problem)
        self.trace.append((problem, plan.status.solver_status))
        return plan


def _traces(scenarios: list, planner: Any) -> list[list[tuple[PlanningProblem, str]]]:
    out = []
    rec = _Recorder(planner)
    for sc in scenarios:
        rec.trace = []
        run_closed_loop(sc, rec)
        out.append(rec.trace)
    return out


def _plan_from_memoryless(mpc: Any, problem: PlanningProblem) -> None:
    """``mpc`` planned ``problem`` from no memory (it then holds that solution as its shifted start)."""
    mpc.reset()
    mpc.plan(problem)


def _min_time(fn: Any, reps: int, before: Any = None) -> float:
    best = math.inf
    for _ in range(reps):
        if before is not None:
            before()
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def measure(items: list[tuple[Optional[PlanningProblem], PlanningProblem]], cfg: OcpConfig, learned: Any,
            timed: int, reps: int) -> dict[str, Any]:
    """items: (previous problem of the loop or None, problem). Per start: iterations, times, agreement."""
    cold = make_planner("mpc", cfg, warm_start=False)
    warm = make_planner("mpc", cfg)
    guessed = make_planner("mpc", cfg, warm_start=False)
    iters: dict[str, list] = {s: [] for s in STARTS}
    times: dict[str, list] = {s: [] for s in STARTS}
    learned_t: list[float] = []
    shifted_used = 0
    paired: dict[str, list] = {s: [] for s in STARTS}   # the three starts where the shifted one exists
    # rel. objective, max |state| difference; plans that succeed / least-violating ones (unavoidable
    # violation: the objective carries the exact penalty or the distance slack's weight)
    worst = {f"{k}_{c}": [0.0, 0.0] for k in ("shifted", "learned") for c in ("success", "violating")}
    for i, (prev, prob) in enumerate(items):
        p = canonical_problem(prob, cfg)
        guess = learned.plan(p)
        ref = cold.plan(p)
        iters["cold"].append(ref.status.iterations)
        g = guessed.plan(p, guess=guess)
        assert guessed.last_start == "guess"
        iters["learned"].append(g.status.iterations)
        plans = {"learned": g}
        s_ok = False
        if prev is not None:
            shift_setup = partial(_plan_from_memoryless, warm, canonical_problem(prev, cfg))
            shift_setup()
            w = warm.plan(p)
            if warm.last_start == "shifted":
                s_ok = True
                shifted_used += 1
                iters["shifted"].append(w.status.iterations)
                for k, n in (("cold", ref), ("shifted", w), ("learned", g)):
                    paired[k].append(n.status.iterations)
                plans["shifted"] = w
        for k, pl in plans.items():
            if pl.status.fallback_used or ref.status.fallback_used:
                continue
            rel = abs(pl.status.objective - ref.status.objective) / max(1.0, abs(ref.status.objective))
            wk = worst[f"{k}_{'success' if ref.status.success else 'violating'}"]
            wk[0] = max(wk[0], rel)
            wk[1] = max(wk[1], float(np.abs(pl.states - ref.states).max()))
        if i < timed:
            times["cold"].append(_min_time(partial(cold.plan, p), reps))
            times["learned"].append(_min_time(partial(guessed.plan, p, guess=guess), reps))
            learned_t.append(_min_time(partial(learned.plan, p), reps))
            if s_ok:
                times["shifted"].append(_min_time(partial(warm.plan, p), reps, shift_setup))
    return {"problems": len(items), "timed": min(timed, len(items)), "shifted_available": shifted_used,
            "iterations": {s: _stats(v) for s, v in iters.items()},
            "time_ms": {s: _stats(np.asarray(v) * 1e3) for s, v in times.items()},
            "learned_plan_time_ms": _stats(np.asarray(learned_t) * 1e3),
            "iterations_where_shifted": {s: _stats(v) for s, v in paired.items()},
            "max_difference_to_cold": {k: {"objective_rel": v[0], "states": v[1]} for k, v in worst.items()}}


def chain_overhead(accepted: list[PlanningProblem], rejected: list[PlanningProblem], cfg: OcpConfig, learned: Any,
                   reps: int) -> dict[str, Any]:
    """What the chain adds to its stages [ms, min over ``reps``]: on problems whose learned plan is
    accepted, the chain (default budget) less the bare learned planner; on problems it hands the MPC,
    the chain with its default budget (0.1 s: the MPC's time limit) less the chain without one
    (budget 0: what enforcing the budget costs)."""
    budgeted = make_planner("plannetx_safe", cfg)
    unlimited = make_planner("plannetx_safe", cfg, budget_s=0.0)
    acc = [_min_time(partial(budgeted.plan, p), reps) - _min_time(partial(learned.plan, p), reps) for p in accepted]
    rej = [_min_time(partial(budgeted.plan, p), reps) - _min_time(partial(unlimited.plan, p), reps) for p in rejected]
    return {"accepted_chain_minus_learned_ms": _stats(np.asarray(acc) * 1e3),
            "rejected_budget_minus_unlimited_ms": _stats(np.asarray(rej) * 1e3)}


def _stats(v: Any) -> dict[str, Optional[float]]:
    a = np.asarray(v, dtype=float)
    if a.size == 0:
        return {"n": 0, "mean": None, "median": None, "p95": None, "max": None}
    return {"n": int(a.size), "mean": float(a.mean()), "median": float(np.median(a)),
            "p95": float(np.quantile(a, 0.95)), "max": float(a.max())}


def main(argv: Optional[list[str]] = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", type=int, default=1540, help="first N scenarios of the synthetic suite")
    ap.add_argument("--commonroad", default="../shared/data/commonroad", help="CommonRoad file or folder ('' = none)")
    ap.add_argument("--sample", type=int, default=2000, help="problems per set (evenly spread), at most")
    ap.add_argument("--timed", type=int, default=400, help="problems per set that are also timed")
    ap.add_argument("--reps", type=int, default=10, help="repetitions per timed problem (minimum kept)")
    ap.add_argument("--chain-timing", type=int, default=0, help="problems of the benchmark's timing pass (0 = none)")
    ap.add_argument("--out", default="", help="JSON output file")
    ap.add_argument("--overwrite", action="store_true", help="replace an existing --out file")
    args = ap.parse_args(argv)
    for name in ("scenarios", "sample", "reps"):
        if getattr(args, name) < 1:
            print(f"error: --{name.replace('_', '-')} must be >= 1", file=sys.stderr)
            return 2
    if args.timed < 0 or args.chain_timing < 0:
        print("error: --timed and --chain-timing must be >= 0", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else None
    if out is not None and out.exists() and not args.overwrite:
        print(f"error: {out} exists (pass --overwrite to replace it)", file=sys.stderr)
        return 2
    set_single_thread()
    speed = machine_speed()
    print(describe(speed), flush=True)
    cfg = OcpConfig()
    scenarios = synthetic_suite(limit=args.scenarios, cfg=cfg)
    if args.commonroad:
        try:
            scenarios += load_commonroad(args.commonroad, cfg)
        except ValueError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
    t0 = time.perf_counter()
    chain = make_planner("plannetx_safe", cfg, budget_s=0.0)
    chain_traces = _traces(scenarios, chain)
    mpc_traces = _traces(scenarios, make_planner("mpc", cfg))
    print(f"closed loops of {len(scenarios)} scenarios: {time.perf_counter() - t0:.0f} s", flush=True)

    def spread(items: list) -> list:
        if len(items) <= args.sample:
            return items
        return [items[int(i)] for i in np.linspace(0, len(items) - 1, args.sample).round()]

    # the chain's MPC holds a shifted start only when it planned the previous step too
    chain_items = [(tr[t - 1][0] if t > 0 and tr[t - 1][1] != "network" else None, tr[t][0])
                   for tr in chain_traces for t in range(len(tr)) if tr[t][1] != "network"]
    mpc_items = [(tr[t - 1][0] if t > 0 else None, tr[t][0]) for tr in mpc_traces for t in range(1, len(tr))]
    n_chain_all = sum(len(tr) for tr in chain_traces)
    stages = {"network": 0, "mpc": 0, "braking": 0}
    for tr in chain_traces:
        for _, st in tr:
            stages["mpc" if st.startswith("mpc_") else st] = stages.get("mpc" if st.startswith("mpc_") else st, 0) + 1
    res: dict[str, Any] = {"machine_speed": speed, "scenarios": len(scenarios), "chain_stages": stages,
                           "chain_mpc_calls": len(chain_items), "chain_plans": n_chain_all}
    learned = chain.learned
    for name, items in (("chain", spread(chain_items)), ("mpc_loop", spread(mpc_items))):
        t1 = time.perf_counter()
        res[name] = measure(items, cfg, learned, args.timed, args.reps)
        print(f"{name}: {len(items)} problems, {time.perf_counter() - t1:.0f} s", flush=True)
    if args.timed:
        acc = spread([tr[t][0] for tr in chain_traces for t in range(len(tr)) if tr[t][1] == "network"])
        res["chain_overhead"] = chain_overhead(acc[:args.timed], [p for _, p in spread(chain_items)[:args.timed]],
                                               cfg, learned, args.reps)
    if args.chain_timing:
        suite = synthetic_suite(limit=args.scenarios, cfg=cfg)
        res["chain_timing"] = timing_pass(suite, ["mpc", "plannetx", "plannetx_safe"], cfg, "mpc",
                                          args.chain_timing, 20)
    _print(res)
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(res, indent=1), encoding="utf-8")
    return 0


def _print(res: dict[str, Any]) -> None:
    print(f"chain: {res['chain_plans']} plans by stage {res['chain_stages']}")
    print("| set | start | problems | IPM iterations median / p95 / mean | time [ms] median / p95 |")
    print("|---|---|---|---|---|")
    for name in ("chain", "mpc_loop"):
        r = res[name]
        for s in STARTS:
            it, tm = r["iterations"][s], r["time_ms"][s]
            if not it["n"]:
                continue
            t = f"{tm['median']:.3f} / {tm['p95']:.3f}" if tm["n"] else "-"
            print(f"| {name} | {s} | {it['n']} | {it['median']:.0f} / {it['p95']:.0f} / {it['mean']:.1f} | {t} |")
        lt = r["learned_plan_time_ms"]
        if lt["n"]:
            print(f"| {name} | (the learned plan itself) | {lt['n']} | | {lt['median']:.3f} / {lt['p95']:.3f} |")
        print(f"  {name}: largest difference to the cold plan {r['max_difference_to_cold']}")
    if "chain_overhead" in res:
        o = res["chain_overhead"]
        a, r = o["accepted_chain_minus_learned_ms"], o["rejected_budget_minus_unlimited_ms"]
        print(f"chain overhead: accepted plan (chain - plannetx) median {a['median']:.3f} ms, p95 {a['p95']:.3f} ms; "
              f"MPC call (budget - no budget) median {r['median']:.3f} ms, p95 {r['p95']:.3f} ms")
    if "chain_timing" in res:
        for k, v in res["chain_timing"].items():
            pt = v["planning"]
            print(f"timing pass {k}: planning median {pt['median_ms']:.3f} ms, p95 {pt['p95_ms']:.3f} ms")


if __name__ == "__main__":
    sys.exit(main())
