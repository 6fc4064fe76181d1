"""The compressed PlanNetX variants side by side in one run (BENCHMARKS.md, Compression).

Per backend: open-loop trajectory and policy MSE (the paper's Table 1 metrics of
``learning.evaluate.evaluate_arrays``) of the backend's own ``predict`` on the first ``--limit``
instances of a test split, the policy's parameter count, the artefact's file size, and planning and
policy time (``plan()`` / ``first_control``; minimum of ``--reps`` repetitions per problem, median
and 95 % quantile over ``--instances`` sampled problems, the method of ``bench-planners``).

    .venv/bin/python benchmarks/compression.py --test data/compress/test --limit 1000 --json out/compression.json
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np


def _params(planner) -> int:
    """Parameters of the backend's policy MLP (weights and biases), from its model arguments."""
    from plannetx_ros.core.learning.structured_prune import policy_params

    args = planner.meta["model_args"]
    return policy_params(10 + 2 * len(args["lookahead"]), int(args["width"]), int(args["depth"]))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--test", default="data/compress/test", help="test split folder")
    ap.add_argument("--limit", type=int, default=1000, help="test instances for the open-loop metrics")
    ap.add_argument("--planners", default="plannetx,plannetx_pruned,plannetx_int8,plannetx_fp16,plannetx_onnx",
                    help="comma-separated BACKEND or BACKEND=ARTEFACT (another artefact of that backend)")
    ap.add_argument("--instances", type=int, default=100, help="sampled problems for the timing")
    ap.add_argument("--reps", type=int, default=10, help="repetitions per problem, minimum kept")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--json", default=None, help="write the rows to this JSON file")
    args = ap.parse_args()

    import torch

    from plannetx_ros.commands._calib import describe, machine_speed
    from plannetx_ros.core.config import OcpConfig
    from plannetx_ros.core.learning import dataset as ds
    from plannetx_ros.core.learning.evaluate import evaluate_arrays
    from plannetx_ros.core.planners import make_planner
    from plannetx_ros.core.sampling import sample_problem

    torch.set_num_threads(1)
    speed = machine_speed()
    print(describe(speed), flush=True)
    cfg = OcpConfig()
    data = ds.load(args.test, cfg, limit=args.limit)
    rng = np.random.default_rng(args.seed)
    problems = [sample_problem(rng, cfg)[0] for _ in range(args.instances)]
    rows = {}
    for name in [p.strip() for p in args.planners.split(",") if p.strip()]:
        backend, _, path = name.partition("=")
        planner = make_planner(backend, cfg, **({"checkpoint": path} if path else {}))
        xs, us = [], []
        for i in range(len(data)):
            X, U = planner.predict(data.x0[i], data.P[i])
            xs.append(X)
            us.append(U)
        m = evaluate_arrays(np.stack(xs), np.stack(us), data.X, data.U)
        plan_t, pol_t = [], []
        for prob in problems:
            planner.plan(prob)
            best_p = best_f = float("inf")
            for _ in range(args.reps):
                t0 = time.perf_counter()
                planner.plan(prob)
                t1 = time.perf_counter()
                planner.first_control(prob)
                t2 = time.perf_counter()
                best_p, best_f = min(best_p, t1 - t0), min(best_f, t2 - t1)
            plan_t.append(best_p)
            pol_t.append(best_f)
        rows[name] = {"traj_mse": m["traj_mse"], "policy_mse": m["policy_mse"], "params": _params(planner),
                      "file_bytes": Path(planner.checkpoint).stat().st_size,
                      "plan_median_ms": float(np.median(plan_t) * 1e3),
                      "plan_p95_ms": float(np.quantile(plan_t, 0.95) * 1e3),
                      "policy_median_ms": float(np.median(pol_t) * 1e3),
                      "policy_p95_ms": float(np.quantile(pol_t, 0.95) * 1e3), "artefact": str(planner.checkpoint)}
        r = rows[name]
        print(f"{name:16s} traj {r['traj_mse']:.4f} policy {r['policy_mse']:.3f} params {r['params']:7d} "
              f"file {r['file_bytes'] / 1024:7.1f} KiB plan {r['plan_median_ms']:.3f}/{r['plan_p95_ms']:.3f} ms "
              f"policy {r['policy_median_ms']:.3f}/{r['policy_p95_ms']:.3f} ms", flush=True)
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump({"machine_speed": speed, "test": data.identity, "instances": args.instances,
                       "reps": args.reps, "rows": rows}, fh, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
