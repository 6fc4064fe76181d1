"""`plannetx-ros train`: train a learned planner from a YAML recipe (``configs/train/``; seeded, resumable).

The epoch line (metrics) is printed once per epoch; a tqdm bar shows the progress inside an epoch.
"""
from __future__ import annotations

import argparse
import json
from typing import Any, Optional

MODELS = ("plannetx", "plannetx_enc", "bc", "plannetx_lu")


def register(p: argparse.ArgumentParser) -> None:
    p.add_argument("--model", choices=MODELS, default=None, help="backend to train (default: the recipe's)")
    p.add_argument("--config", default=None,
                   help="training recipe YAML, e.g. configs/train/plannetx.yaml (default: TrainConfig defaults)")
    p.add_argument("--data", default=None,
                   help="dataset folder of `plannetx-ros dataset`: trains on DATA/train, validates on DATA/val and "
                        "tests on DATA/test if present (default: the recipe's folders)")
    p.add_argument("--ocp", default=None, help="OcpConfig YAML (default: the training data's)")
    p.add_argument("--out", default=None, help="run folder (default: the recipe's); an existing run is resumed")
    p.add_argument("--epochs", type=int, default=None, help="number of epochs (default: the recipe's)")
    p.add_argument("--time-budget", type=float, default=None,
                   help="stop after the epoch that passes this many seconds (default: the recipe's, 0 = none)")
    p.add_argument("--max-train", type=int, default=None,
                   help="use at most this many training instances (default: the recipe's, 0 = all)")
    p.add_argument("--seed", type=int, default=None, help="seed (default: the recipe's)")
    p.add_argument("--export", default=None, help="after training, copy best.pt (+ .json) to this path (default: none)")
    p.add_argument("--overwrite", action="store_true", help="let --export replace an existing checkpoint")
    p.add_argument("--no-progress", action="store_true", help="no progress bar inside an epoch")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import shutil
    from pathlib import Path

    from ..core.config import OcpConfig
    from ..core.learning.train import TrainConfig

    overrides: dict[str, Any] = {"model": args.model, "out": args.out, "epochs": args.epochs,
                                 "time_budget_s": args.time_budget, "max_train": args.max_train, "seed": args.seed}
    if args.data is not None:
        data = Path(args.data)
        for split in ("train", "val"):
            if not (data / split).is_dir():
                raise ValueError(f"--data: {data / split} is not a dataset split folder (`plannetx-ros dataset --out "
                                 f"{data}` makes it)")
        overrides.update(train_data=str(data / "train"), val_data=str(data / "val"),
                         test_data=str(data / "test") if (data / "test").is_dir() else "")
    dst = Path(args.export) if args.export else None
    if dst is not None and dst.exists() and not args.overwrite:
        raise ValueError(f"--export: {dst} already exists (pass --overwrite to replace it)")
    if args.config:
        from ..core.learning.recipe import is_recipe

        if is_recipe(args.config):
            raise ValueError(f"--config: {args.config} is a whole recipe (datasets, rounds, export); run it with "
                             f"`plannetx-ros recipe {args.config}`")
        tcfg = TrainConfig.from_yaml(args.config, **overrides)
    else:
        tcfg = TrainConfig(**{k: v for k, v in overrides.items() if v is not None})
    cfg = OcpConfig.from_yaml(args.ocp) if args.ocp else None
    summary = run_training(tcfg, cfg, progress=not args.no_progress)
    print(json.dumps(summary, indent=1))
    if dst is not None:
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(Path(tcfg.out) / "best.pt", dst)
        shutil.copyfile(Path(tcfg.out) / "best.json", dst.with_suffix(".json"))
        print(f"exported {dst}")
    return 0


def run_training(tcfg: Any, cfg: Any = None, progress: bool = True) -> dict:
    """Train (or resume) ``tcfg`` (a TrainConfig) with the epoch lines and, if ``progress``, a bar inside
    each epoch; returns the training summary (also used by `plannetx-ros recipe`)."""
    from tqdm import tqdm

    from ..core.learning.train import train

    print(f"training {tcfg.model} -> {tcfg.out}", flush=True)
    bar: Optional[tqdm] = None

    def on_batch(epoch: int, done: int, n: int) -> None:
        nonlocal bar
        if not progress:
            return
        if bar is None:
            bar = tqdm(total=n, desc=f"epoch {epoch}", unit="inst", leave=False, dynamic_ncols=True)
        bar.update(done - bar.n)
        if done >= n:  # closed before the validation, so the epoch line is not broken by the bar
            bar.close()
            bar = None

    def show(rec: dict) -> None:
        print(f"epoch {rec['epoch']:4d} train {rec['train_loss']:.4g} val {rec['val_loss']:.4g} "
              f"traj_mse {rec['val_traj_mse']:.4g} policy_mse {rec['val_policy_mse']:.4g} "
              f"best@{rec['best_epoch']} {rec['wall_s']:.0f}s", flush=True)

    try:
        return train(tcfg, cfg, on_epoch=show, on_batch=on_batch)
    finally:
        if bar is not None:
            bar.close()
