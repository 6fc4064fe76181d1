"""`plannetx-ros aggregate`: closed-loop data aggregation (DAgger) for the learned planners.

Drives synthetic scenarios with a mixture of a learned policy and the MPC, labels every visited
problem with the MPC and writes a dataset split that training mixes with sampled data
(``train_data: data/expert/train,data/dagger1``). See ``core/learning/aggregate.py``.
"""
from __future__ import annotations

import argparse
import functools
import json
from typing import Any, Optional


def register(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True, help="new folder for the collected split (refused if it exists)")
    p.add_argument("--policy", default="plannetx",
                   help="learned backend that drives (plannetx, plannetx_enc, plannetx_lu, bc; 'mpc' = the expert's "
                        "own closed-loop states); default plannetx")
    p.add_argument("--checkpoint", default=None, help="checkpoint of the policy (default: the shipped one)")
    p.add_argument("--kinds", default="", help="comma-separated scenario kinds (default: all)")
    p.add_argument("--n-per-kind", type=int, default=50, help="scenarios per kind (default 50)")
    p.add_argument("--seed", type=int, default=100_000,
                   help="first scenario seed (default 100000: away from the benchmark suite's seeds)")
    p.add_argument("--beta", type=float, default=0.0,
                   help="probability of applying the expert's control at a step (default 0: pure DAgger)")
    p.add_argument("--no-perturb", action="store_true", help="keep the scenarios' initial ego states")
    p.add_argument("--rng-seed", type=int, default=0, help="seed of the mixture and the perturbation (default 0)")
    p.add_argument("--workers", type=int, default=1, help="processes (default 1); the result does not depend on it")
    p.set_defaults(func=run)


@functools.lru_cache(maxsize=2)
def _planners(policy_name: str, checkpoint: Optional[str]) -> tuple[Any, Any]:
    """(policy or None for 'mpc', the labelling MPC), built once per process: a job is a block of
    scenarios, and a worker runs many (``collect`` resets the policy per scenario; the expert plans
    cold)."""
    from ..core.config import OcpConfig
    from ..core.planners import make_planner

    cfg = OcpConfig()
    policy = None
    if policy_name != "mpc":
        policy = make_planner(policy_name, cfg, **({"checkpoint": checkpoint} if checkpoint else {}))
    return policy, make_planner("mpc", cfg, warm_start=False)


def _collect_part(args: tuple) -> dict:
    policy_name, checkpoint, acfg_dict = args
    from ..core.config import OcpConfig
    from ..core.learning.aggregate import AggregateConfig, collect

    policy, expert = _planners(policy_name, checkpoint)
    return collect(policy, OcpConfig(), AggregateConfig(**acfg_dict), expert=expert)


def config_of(args: argparse.Namespace) -> Any:
    """The AggregateConfig of the parsed options (also used by `plannetx-ros recipe` to check a folder)."""
    from ..core.learning.aggregate import AggregateConfig

    kinds = tuple(k.strip() for k in args.kinds.split(",") if k.strip())
    return AggregateConfig(kinds=kinds, n_per_kind=args.n_per_kind, seed=args.seed, beta=args.beta,
                           perturb=not args.no_perturb, rng_seed=args.rng_seed)


def run(args: argparse.Namespace) -> int:
    import dataclasses
    from pathlib import Path

    import numpy as np
    from tqdm import tqdm

    from ..core.config import OcpConfig
    from ..core.learning.aggregate import write_split

    if Path(args.out).exists():
        raise ValueError(f"--out: {args.out} already exists; choose a new folder")
    if args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")
    acfg = config_of(args)
    cfg = OcpConfig()
    # one job per kind and seed block: each has its own rng stream, so the result is the same for any --workers
    block = 10
    jobs = []
    for kind in acfg.kinds:
        for lo in range(0, acfg.n_per_kind, block):
            part = dataclasses.replace(acfg, kinds=(kind,), n_per_kind=min(block, acfg.n_per_kind - lo),
                                       seed=acfg.seed + lo, rng_seed=acfg.rng_seed * 100_003 + len(jobs))
            jobs.append((args.policy, args.checkpoint, dataclasses.asdict(part)))
    results = []
    with tqdm(total=len(jobs), desc="aggregate", unit="job") as bar:
        if args.workers == 1:
            for job in jobs:
                results.append(_collect_part(job))
                bar.update()
        else:
            import multiprocessing as mp

            with mp.get_context("spawn").Pool(args.workers) as pool:
                for res in pool.imap(_collect_part, jobs):
                    results.append(res)
                    bar.update()
    arrays = {k: (results[0][k] if k == "T" else np.concatenate([r[k] for r in results])) for k in results[0]}
    source = f"{args.policy}:{args.checkpoint or 'shipped'}"
    info = write_split(args.out, arrays, cfg, acfg, source)
    print(json.dumps(info, indent=1))
    return 0
