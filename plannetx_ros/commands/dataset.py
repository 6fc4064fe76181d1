"""`plannetx-ros dataset`: generate the expert dataset (train/val/test splits) with the mpc backend."""
from __future__ import annotations

import argparse
import sys
import time


def register(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", default="data/expert", help="output folder; splits go to OUT/<split> (default data/expert)")
    p.add_argument("--ocp", default=None, help="OcpConfig YAML (default: built-in defaults = params/ocp.yaml)")
    p.add_argument("--train", type=int, default=100_000, help="training instances (paper: 100000)")
    p.add_argument("--val", type=int, default=33_333, help="validation instances (paper: 33333)")
    p.add_argument("--test", type=int, default=33_333, help="test instances (paper: 33333)")
    p.add_argument("--splits", default="train,val,test", help="comma-separated splits to generate")
    p.add_argument("--shard-size", type=int, default=2000, help="instances per shard (resume granularity)")
    p.add_argument("--seed", type=int, default=0, help="base seed (each split and shard derives its own)")
    p.add_argument("--workers", type=int, default=1, help="worker processes, or Ray CPUs with --ray (default 1)")
    p.add_argument("--ray", nargs="?", const="local", default=None, metavar="ADDRESS",
                   help="solve the shards as Ray tasks: a local instance with --workers CPUs, or the cluster at "
                        "ADDRESS (optional extra: pip install 'plannetx_ros[ray]'); the data are the same")
    p.add_argument("--widened", action="store_true",
                   help="the widened distribution: limits down to 3 m/s, standstill and following leads, cut-outs, "
                        "second cut-ins (core/sampling.py); default: the paper's")
    p.add_argument("--slack-keep", type=float, default=1e-3,
                   help="keep instances whose optimal plan violates the safety distance by at most this [m] "
                        "(default 1e-3: the paper's crash-free filter)")
    p.add_argument("--overspeed", action="store_true",
                   help="initial speed up to v_max regardless of the current limit (sampling.py)")
    p.set_defaults(func=run)


def _bar(info: dict, split: str) -> None:
    done, total = info["done"], info["total"]
    width = 30
    fill = int(width * done / max(total, 1))
    sys.stdout.write(f"\r[{split:5s}] |{'#' * fill}{'.' * (width - fill)}| shard {done}/{total} "
                     f"{info['samples']} new samples, {info['samples_per_s']:.0f} samples/s, "
                     f"rejected {100 * info['rejection_rate']:.1f}%   ")
    sys.stdout.flush()


def split_configs(args: argparse.Namespace) -> list:
    """(split, DatasetConfig) of each requested split (also used by `plannetx-ros recipe` to check a folder)."""
    from ..core.learning.dataset import DatasetConfig

    sizes = {"train": args.train, "val": args.val, "test": args.test}
    splits = [s.strip() for s in args.splits.split(",") if s.strip()]
    for split in splits:
        if split not in sizes:
            raise ValueError(f"--splits: unknown split {split!r}; valid: train, val, test")
    return [(split, DatasetConfig(split=split, n_samples=sizes[split], shard_size=args.shard_size, seed=args.seed,
                                  workers=args.workers, overspeed=args.overspeed, widened=args.widened,
                                  slack_keep=args.slack_keep)) for split in splits]


def run(args: argparse.Namespace) -> int:
    import functools
    from pathlib import Path

    from ..core.config import OcpConfig
    from ..core.learning.dataset import generate
    from ..core.planners import make_planner

    cfg = OcpConfig.from_yaml(args.ocp) if args.ocp else OcpConfig()
    configs = split_configs(args)
    print(f"OcpConfig hash {cfg.config_hash()}, seed {args.seed}, {args.workers} worker(s)")
    for split, dcfg in configs:
        t0 = time.perf_counter()
        stats = generate(Path(args.out) / split, cfg, dcfg, progress=lambda i, s=split: _bar(i, s),
                         expert=functools.partial(make_planner, "mpc", warm_start=False), ray_address=args.ray)
        print()
        print(f"[{split}] {stats['samples']} samples in {Path(args.out) / split}: generated {stats['generated']} "
              f"now ({stats['skipped_shards']} shards resumed), tried {stats['tried']}, rejection rate "
              f"{100 * stats['rejection_rate']:.2f}% (crash unavoidable {stats['rejected_crash']}, infeasible "
              f"start {stats['rejected_infeasible']}, solver failure {stats['rejected_fail']}), "
              f"{stats['samples_per_s']:.0f} samples/s, "
              f"{time.perf_counter() - t0:.1f} s")
    return 0
