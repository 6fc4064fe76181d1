"""Where a PlanNetX checkpoint's trajectory error is, on a test split.

    .venv/bin/python benchmarks/error_analysis.py [checkpoint] [split] [n_worst]

Prints the per-instance trajectory MSE (the metric of ``plannetx-ros evaluate``) split by instance
type (limit change: drop / rise; cut-in: the lead prediction jumps), the share of the total error
held by the worst 0.1 / 1 / 10 %, and for the ``n_worst`` (default 40) worst instances whether the
expert's plan itself jumps: the MPC re-solved from 6 starts perturbed by N(0, 0.05) in v, a, j
(seed 0); ``jump`` is the largest trajectory MSE between the perturbed and the original optimum.
"""
from __future__ import annotations

import math
import sys

import numpy as np
import torch

from plannetx_ros.core.config import OcpConfig
from plannetx_ros.core.learning import dataset as ds
from plannetx_ros.core.learning.checkpoint import load_checkpoint
from plannetx_ros.core.learning.models import predict
from plannetx_ros.core.planners import make_planner
from plannetx_ros.core.types import PlanningProblem


def problem_of(x0: np.ndarray, P: np.ndarray) -> PlanningProblem:
    """The PlanningProblem behind a dataset row (inverse of ``dataset.problem_params``)."""
    sc = P[0, 5]
    sl = (P[0, 3], P[0, 4], sc) if math.isfinite(sc) else (P[0, 3], P[0, 3], math.inf)
    return PlanningProblem(x0=x0.copy(), lead=P[:, :3].copy(), speed_limit=sl)


def main() -> None:
    ckpt = sys.argv[1] if len(sys.argv) > 1 else "plannetx_ros/models/plannetx.pt"
    split = sys.argv[2] if len(sys.argv) > 2 else "data/expert/test"
    n_worst = int(sys.argv[3]) if len(sys.argv) > 3 else 40
    torch.set_num_threads(2)
    model, _ = load_checkpoint(ckpt)
    d = ds.load(split)
    with torch.inference_mode():
        Xh = np.concatenate([predict(model, torch.as_tensor(d.x0[i:i + 4096], dtype=torch.float32),
                                     torch.as_tensor(d.P[i:i + 4096], dtype=torch.float32))[0].double().numpy()
                             for i in range(0, len(d), 4096)])
    inst = ((Xh[:, 1:] - d.X[:, 1:]) ** 2).mean(axis=(1, 2))
    print(f"{ckpt} on {split} ({len(d)} instances): trajectory MSE {inst.mean():.5f}")
    change = np.isfinite(d.P[:, 0, 5])
    rise = change & (d.P[:, 0, 4] > d.P[:, 0, 3])
    drop = change & (d.P[:, 0, 4] < d.P[:, 0, 3])
    # a cut-in: the lead's predicted gap increments jump by more than 3 m between stages
    cut = np.abs(np.diff(np.diff(d.P[:, :, 0], axis=1), axis=1)).max(axis=1) > 3.0
    for name, m in [("no change, no cut-in", ~change & ~cut), ("limit change", change), ("  drop", drop),
                    ("  rise", rise), ("cut-in", cut)]:
        print(f"{name:22s} share {m.mean():6.3f}  mean MSE {inst[m].mean():.5f}  "
              f"share of error {inst[m].sum() / inst.sum():.3f}")
    q = np.sort(inst)[::-1]
    c = np.cumsum(q) / q.sum()
    print("share of the error in the worst " + ", ".join(f"{f:g}: {c[max(int(f * len(q)), 1) - 1]:.2f}"
                                                         for f in (0.001, 0.01, 0.1)))
    cfg = OcpConfig()
    mpc = make_planner("mpc", cfg)
    rng = np.random.default_rng(0)
    jumps = []
    for i in np.argsort(inst)[::-1][:n_worst]:
        base = mpc.plan(problem_of(d.x0[i], d.P[i]))
        mpc.reset()
        worst = 0.0
        for _ in range(6):
            x = d.x0[i] + rng.normal(size=4) * np.array([0.0, 0.05, 0.05, 0.05])
            x[1] = max(x[1], 0.0)
            p = mpc.plan(problem_of(x, d.P[i]))
            mpc.reset()
            worst = max(worst, float(((p.states[1:] - base.states[1:]) ** 2).mean()))
        jumps.append(worst)
        print(f"instance {i:6d}: model MSE {inst[i]:.3f}, expert jump {worst:.3f}, crossing stage "
              f"{base.status.crossing_stage}, v0 {d.x0[i, 1]:.2f} limit {d.P[i, 0, 3]:.2f}")
    jumps = np.array(jumps)
    print(f"worst {n_worst}: {int((jumps > 0.1).sum())} where the expert jumps by > 0.1 (trajectory MSE)")


if __name__ == "__main__":
    main()
