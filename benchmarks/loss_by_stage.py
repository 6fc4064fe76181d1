"""Where a checkpoint's training loss L^x sits: per state component and per horizon stage.

    .venv/bin/python benchmarks/loss_by_stage.py CHECKPOINT DATA [DATA ...] [--limit 20000] [--gamma 0.98]

For each dataset folder (the first ``--limit`` instances of a random permutation, seed 0) prints the
discounted squared state error of the checkpoint's roll-out, gamma^k |x_k - x*_k|^2 / N (W = I), as the
share carried by s, v, a, j and by stages 1-5, 6-15 and 16-30, and the share of the first stage's jerk
(j_1 = j_0 + t_d u_0 under the box projection: the only part the applied control alone sets).
"""
from __future__ import annotations

import argparse

import numpy as np
import torch

from plannetx_ros.core.config import OcpConfig
from plannetx_ros.core.learning import dataset as ds
from plannetx_ros.core.learning.checkpoint import load_checkpoint


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoint")
    ap.add_argument("data", nargs="+", help="dataset folders (plannetx-ros dataset / aggregate)")
    ap.add_argument("--limit", type=int, default=20000, help="instances per folder (default 20000)")
    ap.add_argument("--gamma", type=float, default=0.98, help="the loss's discount (default 0.98)")
    args = ap.parse_args()
    cfg = OcpConfig()
    torch.set_num_threads(1)
    model, _ = load_checkpoint(args.checkpoint, cfg)
    for path in args.data:
        d = ds.load(path, cfg)
        idx = np.random.default_rng(0).permutation(len(d))[:args.limit]
        x0, P, X = (np.asarray(a)[idx] for a in (d.x0, d.P, d.X))
        with torch.inference_mode():
            Xh, _ = model(torch.as_tensor(x0, dtype=torch.float32), torch.as_tensor(P, dtype=torch.float32))
        n = X.shape[1] - 1
        w = args.gamma ** np.arange(1, n + 1)
        e = (Xh.numpy()[:, 1:] - X[:, 1:]) ** 2 * w[None, :, None] / n   # (B, N, 4)
        total = float(e.sum(axis=(1, 2)).mean())
        comp = e.sum(axis=1).mean(axis=0) / total
        stage = e.sum(axis=2).mean(axis=0) / total
        print(f"{path} (n={len(idx)}, loss {total:.4g}): s / v / a / j {' / '.join(f'{c:.0%}' for c in comp)}; "
              f"stages 1-5 {stage[:5].sum():.0%}, 6-15 {stage[5:15].sum():.0%}, 16-30 {stage[15:].sum():.0%}; "
              f"first stage's jerk {float(e[:, 0, 3].mean()) / total:.0%}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
