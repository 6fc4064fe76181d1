"""IPM iterations per plan of the MPC (deterministic, so comparable across machines and versions).

    .venv/bin/python benchmarks/iterations.py [--instances 200] [--seed 0] [--save objectives.npy]

The instances of `plannetx-ros bench mpc` (default and overspeed samplers, crash-unavoidable ones
dropped): each planned once cold, then its next MPC step warm. Prints mean / p95 / max of the IPM
iterations per plan; ``--save`` writes the objectives (cold, warm per instance; default sampler
first) to compare two versions' optima. Run it on another checkout with PYTHONPATH=<checkout>.
"""
from __future__ import annotations

import argparse

import numpy as np

from plannetx_ros.core.config import OcpConfig
from plannetx_ros.core.planners.mpc import MpcPlanner
from plannetx_ros.core.sampling import is_crash_free, next_step_problem, sample_problem


def run(cfg: OcpConfig, overspeed: bool, n: int, seed: int) -> np.ndarray:
    planner = MpcPlanner(cfg)
    rng = np.random.default_rng(seed)
    cold, warm, objs, fallbacks = [], [], [], 0
    while len(warm) < n:
        p, _ = sample_problem(rng, cfg, overspeed=overspeed)
        planner.reset()
        first = planner.plan(p)
        if not is_crash_free(first.status.max_slack) and not first.status.fallback_used:
            continue
        nxt = planner.plan(next_step_problem(p, first.states, cfg.t_d))
        cold.append(first.status.iterations)
        warm.append(nxt.status.iterations)
        objs.append((first.status.objective, nxt.status.objective))
        fallbacks += first.status.fallback_used + nxt.status.fallback_used

    def q(a: list) -> str:
        a = np.asarray(a)
        return f"{a.mean():.1f} / {np.quantile(a, 0.95):.0f} / {a.max()}"

    print(f"{'overspeed' if overspeed else 'default  '}  cold {q(cold)}  warm {q(warm)}  fallbacks {fallbacks}",
          flush=True)
    return np.array(objs)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--instances", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--save", default=None, help="write the objectives to this .npy file")
    args = ap.parse_args()
    cfg = OcpConfig()
    print("IPM iterations per plan, mean / p95 / max")
    objs = np.concatenate([run(cfg, False, args.instances, args.seed), run(cfg, True, args.instances, args.seed)])
    if args.save:
        np.save(args.save, objs)


if __name__ == "__main__":
    main()
