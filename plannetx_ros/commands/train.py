"""`plannetx-ros train`: train a learned planner from a YAML config (seeded, resumable)."""
from __future__ import annotations

import argparse
import json


def register(p: argparse.ArgumentParser) -> None:
    p.add_argument("--model", choices=("plannetx", "plannetx_enc", "bc", "plannetx_lu"), default=None,
                   help="backend to train (overrides the YAML)")
    p.add_argument("--config", default=None, help="training YAML, e.g. configs/train/plannetx.yaml (default: TrainConfig defaults)")
    p.add_argument("--ocp", default=None, help="OcpConfig YAML (default: the training data's)")
    p.add_argument("--out", default=None, help="run folder (overrides the YAML); an existing run is resumed")
    p.add_argument("--epochs", type=int, default=None, help="override epochs")
    p.add_argument("--time-budget", type=float, default=None, help="stop after this many seconds (override)")
    p.add_argument("--max-train", type=int, default=None, help="use at most this many training instances")
    p.add_argument("--seed", type=int, default=None, help="override seed")
    p.add_argument("--export", default=None, help="after training, copy best.pt (+ .json) to this path")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import shutil
    from pathlib import Path

    from ..core.config import OcpConfig
    from ..core.learning.train import TrainConfig, train

    overrides = {"model": args.model, "out": args.out, "epochs": args.epochs, "time_budget_s": args.time_budget,
                 "max_train": args.max_train, "seed": args.seed}
    if args.config:
        tcfg = TrainConfig.from_yaml(args.config, **overrides)
    else:
        tcfg = TrainConfig(**{k: v for k, v in overrides.items() if v is not None})
    cfg = OcpConfig.from_yaml(args.ocp) if args.ocp else None
    print(f"training {tcfg.model} -> {tcfg.out}")

    def show(rec: dict) -> None:
        print(f"epoch {rec['epoch']:4d} train {rec['train_loss']:.4g} val {rec['val_loss']:.4g} "
              f"traj_mse {rec['val_traj_mse']:.4g} policy_mse {rec['val_policy_mse']:.4g} "
              f"best@{rec['best_epoch']} {rec['wall_s']:.0f}s", flush=True)

    summary = train(tcfg, cfg, on_epoch=show)
    print(json.dumps(summary, indent=1))
    if args.export:
        dst = Path(args.export)
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(Path(tcfg.out) / "best.pt", dst)
        shutil.copyfile(Path(tcfg.out) / "best.json", dst.with_suffix(".json"))
        print(f"exported {dst}")
    return 0
