"""`plannetx-ros bench mpc|planners|ros|logger|scan|branching`: the timing benchmarks (paper method).

``bench planners`` is :mod:`.bench_planners`, ``bench ros`` and ``bench logger`` are :mod:`.bench_ros`;
``bench mpc``, ``scan`` and ``branching`` live here.

``bench mpc``: MPC planning time with the paper's method.

Instances from the paper's training distribution (``core.sampling``), crash-unavoidable ones
dropped; each instance solved ``--repeats`` times, the minimum kept; then the median and the 95 %
quantile across instances. Cold: no memory. Warm: the next MPC step (ego at the plan's stage 1,
lead prediction shifted), warm-started from the shifted previous solution and crossing stage.
"""
from __future__ import annotations

import argparse
import datetime as _dt
import platform
import sys
import time
from pathlib import Path

import numpy as np

from ._jsonio import dumps


def register(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="target", metavar="<target>", required=True)
    m = sub.add_parser("mpc", help="MPC cold and warm planning time")
    m.add_argument("--instances", type=int, default=200, help="number of crash-free instances (default 200)")
    m.add_argument("--repeats", type=int, default=20, help="solves per instance, minimum kept (default 20)")
    m.add_argument("--seed", type=int, default=0, help="instance seed (default 0)")
    m.add_argument("--planner", default="mpc", help="registered MPC backend to time (default mpc)")
    m.add_argument("--mode", choices=["global", "local"], default="global", help="mpc mode (default global)")
    m.add_argument("--bnb", choices=["native", "python"], default="native",
                   help="where the mpc branch-and-bound runs: C (default) or its Python reference (same solves)")
    m.add_argument("--config", default=None, help="OcpConfig YAML (default: built-in defaults = params/ocp.yaml)")
    m.add_argument("--overspeed", action="store_true",
                   help="draw the initial speed up to v_max regardless of the current limit (harder instances)")
    m.add_argument("--json", default=None, help="also write the results to this new JSON file (default: none)")
    m.add_argument("--overwrite", action="store_true", help="replace an existing --json file")
    m.set_defaults(func=run_mpc)
    sc = sub.add_parser("scan", help="robustness scan: plan statuses over many random instances (crashes included)")
    sc.add_argument("--instances", type=int, default=1500, help="instances per sampler (default 1500)")
    sc.add_argument("--seed", type=int, default=7, help="instance seed (default 7)")
    sc.add_argument("--planner", default="mpc", help="backend (default mpc)")
    sc.set_defaults(func=run_scan)
    br = sub.add_parser("branching", help="compare the MPC branching rules in IPM iterations per plan (deterministic)")
    br.add_argument("--instances", type=int, default=200, help="random crash-free instances (default 200)")
    br.add_argument("--seeds", type=int, default=4, help="closed-loop scenario seeds per limit kind (default 4)")
    br.set_defaults(func=run_branching)
    from . import bench_planners, bench_ros

    bench_planners.register(sub.add_parser("planners", help="planning and policy time of every planner, learned "
                                                            "and MPC (the paper's timing table)"))
    bench_ros.register_latency(sub.add_parser("ros", help="scenario/ego_state -> planner/plan latency across "
                                                          "processes, per backend"))
    bench_ros.register_logger(sub.add_parser("logger", help="mcap_logger loss and throughput"))


def _quantiles(x: np.ndarray) -> dict:
    return {"median_ms": float(np.median(x) * 1e3), "p95_ms": float(np.quantile(x, 0.95) * 1e3),
            "max_ms": float(np.max(x) * 1e3)}


def run_mpc(args: argparse.Namespace) -> int:
    from ..core.config import OcpConfig
    from ..core.planners import make_planner
    from ..core.sampling import is_crash_free, next_step_problem, sample_problem

    if args.instances < 1 or args.repeats < 1:
        raise ValueError("--instances and --repeats must be >= 1")
    if args.json and Path(args.json).exists() and not args.overwrite:
        raise ValueError(f"--json: {args.json} already exists (pass --overwrite to replace it)")
    cfg = OcpConfig.from_yaml(args.config) if args.config else OcpConfig()
    kwargs = {"mode": args.mode, "bnb": args.bnb} if args.planner.startswith("mpc") else {}
    planner = make_planner(args.planner, cfg, **kwargs)
    rng = np.random.default_rng(args.seed)
    rows = []
    drawn = 0
    from ._calib import describe, machine_speed

    speed = machine_speed()
    print(describe(speed), flush=True)
    t_start = time.perf_counter()
    while len(rows) < args.instances:
        problem, info = sample_problem(rng, cfg, overspeed=args.overspeed)
        drawn += 1
        planner.reset()
        first = planner.plan(problem)
        if not is_crash_free(first.status.max_slack) and not first.status.fallback_used:
            continue
        nxt = next_step_problem(problem, first.states, cfg.t_d)
        cold, warm = np.inf, np.inf
        for _ in range(args.repeats):
            # each cold plan of ``problem`` leaves the warm start that the next step uses
            planner.reset()
            t0 = time.perf_counter()
            pc = planner.plan(problem)
            cold = min(cold, time.perf_counter() - t0)
            t0 = time.perf_counter()
            pw = planner.plan(nxt)
            warm = min(warm, time.perf_counter() - t0)
        rows.append({"change": info.has_change, "cutin": info.has_cutin, "cold_s": cold, "warm_s": warm,
                     "cold_iters": pc.status.iterations, "warm_iters": pw.status.iterations,
                     "cold_solves": pc.status.convex_solves, "warm_solves": pw.status.convex_solves,
                     "cold_fail": bool(pc.status.fallback_used), "warm_fail": bool(pw.status.fallback_used)})
        if sys.stdout.isatty():
            print(f"\r{len(rows)}/{args.instances} instances", end="", flush=True)
        elif len(rows) % 50 == 0:
            print(f"{len(rows)}/{args.instances} instances", flush=True)
    if sys.stdout.isatty():
        print()
    cold = np.array([r["cold_s"] for r in rows])
    warm = np.array([r["warm_s"] for r in rows])
    change = np.array([r["change"] for r in rows])
    result = {
        "date": _dt.date.today().isoformat(), "machine": platform.processor() or platform.machine(),
        "planner": args.planner, "mode": args.mode, "bnb": args.bnb, "overspeed": args.overspeed,
        "instances": len(rows), "drawn": drawn,
        "rejected_crash": drawn - len(rows), "repeats": args.repeats, "seed": args.seed,
        "cold": _quantiles(cold), "warm": _quantiles(warm),
        "cold_change": _quantiles(cold[change]) if change.any() else None,
        "warm_change": _quantiles(warm[change]) if change.any() else None,
        "iterations": {"cold_mean": float(np.mean([r["cold_iters"] for r in rows])),
                       "warm_mean": float(np.mean([r["warm_iters"] for r in rows]))},
        "convex_solves": {"cold_mean": float(np.mean([r["cold_solves"] for r in rows])),
                          "cold_max": int(np.max([r["cold_solves"] for r in rows])),
                          "warm_mean": float(np.mean([r["warm_solves"] for r in rows])),
                          "warm_max": int(np.max([r["warm_solves"] for r in rows]))},
        "failures": {"cold": int(sum(r["cold_fail"] for r in rows)), "warm": int(sum(r["warm_fail"] for r in rows))},
        "wall_s": time.perf_counter() - t_start, "machine_speed": speed,
    }
    print(f"planner {args.planner} ({args.mode}, bnb {args.bnb}), {len(rows)} crash-free instances "
          f"({drawn - len(rows)} of {drawn} drawn rejected), min of {args.repeats} solves each")
    print(f"{'':22s} {'median ms':>10s} {'p95 ms':>10s} {'max ms':>10s}")
    for key, label in (("cold", "cold (all)"), ("warm", "warm (all)"), ("cold_change", "cold (limit change)"),
                       ("warm_change", "warm (limit change)")):
        q = result[key]
        if q:
            print(f"{label:22s} {q['median_ms']:10.3f} {q['p95_ms']:10.3f} {q['max_ms']:10.3f}")
    it, cs, fl = result["iterations"], result["convex_solves"], result["failures"]
    print(f"IPM iterations per plan (mean): cold {it['cold_mean']:.1f}, warm {it['warm_mean']:.1f}")
    print(f"convex solves per plan: cold mean {cs['cold_mean']:.2f} max {cs['cold_max']}, "
          f"warm mean {cs['warm_mean']:.2f} max {cs['warm_max']}")
    print(f"failures (fallback plans): cold {fl['cold']}, warm {fl['warm']}")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            fh.write(dumps({"summary": result, "instances": rows}, indent=2))
    return 0


def run_scan(args: argparse.Namespace) -> int:
    """Count plan statuses over random instances of both samplers; exit 1 if any plan fell back."""
    import collections

    from ..core.config import OcpConfig
    from ..core.planners import make_planner
    from ..core.sampling import sample_problem

    if args.instances < 1:
        raise ValueError("--instances must be >= 1")
    cfg = OcpConfig()
    planner = make_planner(args.planner, cfg, warm_start=False) if args.planner.startswith("mpc") \
        else make_planner(args.planner, cfg)
    counts: collections.Counter = collections.Counter()
    for overspeed in (False, True):
        rng = np.random.default_rng(args.seed)
        for _ in range(args.instances):
            problem, _info = sample_problem(rng, cfg, overspeed=overspeed)
            plan = planner.plan(problem)
            if not (np.all(np.isfinite(plan.states)) and np.all(np.isfinite(plan.controls))):
                counts[(overspeed, "non-finite")] += 1
            counts[(overspeed, plan.status.solver_status)] += 1
    for (overspeed, status), n in sorted(counts.items()):
        print(f"{'overspeed' if overspeed else 'default':10s} {status:16s} {n}")
    return 1 if any(k[1] in ("fallback", "non-finite") for k in counts) else 0


def run_branching(args: argparse.Namespace) -> int:
    """IPM iterations per plan for each branching rule: closed loop on the speed-limit scenarios
    (warm, as the node runs) and the warm next step of random instances (default sampler)."""
    from ..core.config import OcpConfig
    from ..core.planners.mpc import MpcPlanner
    from ..core.sampling import is_crash_free, next_step_problem, sample_problem
    from ..core.scenarios import make_scenario
    from ..core.sim import run_closed_loop

    cfg = OcpConfig()

    class _Counting:
        """Wraps a planner and records the IPM iterations of every plan."""

        def __init__(self, inner: MpcPlanner) -> None:
            self.inner, self.name, self.config, self.iterations = inner, inner.name, inner.config, []

        def plan(self, problem):  # noqa: ANN001, ANN201
            plan = self.inner.plan(problem)
            self.iterations.append(plan.status.iterations)
            return plan

        def reset(self) -> None:
            self.inner.reset()

    rng = np.random.default_rng(0)
    ref = MpcPlanner(cfg, warm_start=False)
    problems = []
    while len(problems) < args.instances:
        p, _ = sample_problem(rng, cfg)
        if is_crash_free(ref.plan(p).status.max_slack):
            problems.append(p)
    print(f"{'branching':10s} {'closed loop mean / p95 / max':>30s} {'random warm mean / p95 / max':>30s}")
    for rule in ("crossing", "bisect", "hybrid"):
        loop = []
        for kind in ("speed_limit_down", "speed_limit_up"):
            for seed in range(args.seeds):
                counter = _Counting(MpcPlanner(cfg, branching=rule))
                run_closed_loop(make_scenario(kind, seed), counter)
                loop += counter.iterations
        mpc = MpcPlanner(cfg, branching=rule)
        warm = []
        for p in problems:
            mpc.reset()
            first = mpc.plan(p)
            warm.append(mpc.plan(next_step_problem(p, first.states, cfg.t_d)).status.iterations)
        a, w = np.array(loop), np.array(warm)
        print(f"{rule:10s} {a.mean():12.1f} / {np.quantile(a, 0.95):5.0f} / {a.max():5d} "
              f"{w.mean():12.1f} / {np.quantile(w, 0.95):5.0f} / {w.max():5d}")
    return 0
