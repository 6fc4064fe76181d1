"""A/B of TrainConfig.sampling: one fine-tuning epoch of the shipped plannetx, uniform batches vs
loss-proportional importance sampling, same data, seed, learning rate and weight averaging.

    .venv/bin/python benchmarks/ab_sampling.py [n_train] [variants...]

variants: uniform, loss:<mix> (default: uniform loss:0.5 loss:0.2). Prints the validation trajectory
MSE (averaged and raw weights) after the epoch, and the wall time, one line per variant.
"""
from __future__ import annotations

import json
import logging
import sys
import tempfile
import time

from plannetx_ros.core.learning import dataset as ds
from plannetx_ros.core.learning.checkpoint import read_checkpoint
from plannetx_ros.core.learning.train import TrainConfig, train

SHIPPED = "plannetx_ros/models/plannetx.pt"


def main() -> None:
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    n_train = int(sys.argv[1]) if len(sys.argv) > 1 else 300_000
    variants = sys.argv[2:] or ["uniform", "loss:0.5", "loss:0.2"]
    args = read_checkpoint(SHIPPED)["model_args"]
    tr = ds.load("data/expert/train", limit=n_train)
    va = ds.load("data/expert/val", limit=10_000)
    rows = []
    for v in variants:
        kind, _, mix = v.partition(":")
        with tempfile.TemporaryDirectory() as out:
            tcfg = TrainConfig(model="plannetx", out=out, init_from=SHIPPED, width=args["width"], depth=args["depth"],
                               lookahead=tuple(args["lookahead"]), lr=4e-5, batch_size=256, epochs=1, seed=5,
                               threads=2, ema=0.9995, sampling=kind, sampling_mix=float(mix or 0.5))
            t0 = time.perf_counter()
            train(tcfg, None, tr, va)
            rec = json.loads(open(f"{out}/metrics.jsonl").read().splitlines()[-1])
        rows.append({"variant": v, "val_traj_mse": rec["val_traj_mse"], "val_traj_mse_raw": rec["val_traj_mse_raw"],
                     "val_loss": rec["val_loss"], "wall_s": round(time.perf_counter() - t0, 1)})
        print(json.dumps(rows[-1]), flush=True)


if __name__ == "__main__":
    main()
