"""`plannetx-ros evaluate`: the paper's Table 1 (open-loop trajectory and policy MSE) on the test set."""
from __future__ import annotations

import argparse
import json

from ._jsonio import dumps


def register(p: argparse.ArgumentParser) -> None:
    p.add_argument("--test", default="data/expert/test", help="test split folder (from `plannetx-ros dataset`)")
    p.add_argument("--models", default="bc,plannetx,plannetx_enc,plannetx_lu",
                   help="comma-separated backend[=checkpoint] entries, one row each; a backend without "
                        "=checkpoint uses its shipped checkpoint (default: %(default)s)")
    p.add_argument("--limit", type=int, default=0, help="evaluate on the first LIMIT instances (default 0 = all)")
    p.add_argument("--json", default=None, help="also write the metrics to this new JSON file (default: none)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --json file")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    import torch

    from ..core.config import OcpConfig
    from ..core.learning import dataset as ds
    from ..core.learning.checkpoint import load_checkpoint
    from ..core.learning.evaluate import PAPER_TABLE1, evaluate_model
    from ..core.planners.learned import BACKENDS, shipped_checkpoint

    if args.limit < 0:
        raise ValueError(f"--limit must be >= 0, got {args.limit}")
    if args.json and Path(args.json).exists() and not args.overwrite:
        raise ValueError(f"--json: {args.json} already exists (pass --overwrite to replace it)")
    entries = [e.strip() for e in args.models.split(",") if e.strip()]
    if not entries:
        raise ValueError("--models names no backend")
    if len(set(entries)) != len(entries):
        raise ValueError(f"--models: an entry is repeated in {args.models!r}")
    torch.set_num_threads(1)
    data = ds.load(args.test, limit=args.limit or None)
    with open(Path(args.test) / "manifest.json", encoding="utf-8") as fh:
        cfg = OcpConfig.from_dict(json.load(fh)["ocp_config"])
    rows = {}
    for entry in entries:  # one row per entry: "plannetx" and "plannetx=PATH" are two rows
        name, _, path = entry.partition("=")
        if name not in BACKENDS:
            raise ValueError(f"--models: unknown backend {name!r}; valid: {', '.join(BACKENDS)}")
        ck = Path(path) if path else shipped_checkpoint(name)
        if not ck.exists():
            print(f"{name}: no checkpoint at {ck}, skipped")
            continue
        model, meta = load_checkpoint(ck, cfg)
        rows[entry] = {**evaluate_model(model, data), "backend": name, "checkpoint": str(ck)}
    print(f"Open-loop performance on {len(data)} test instances ({args.test}); MSE in SI units "
          "(trajectory: states k=1..N, all 4 components; policy: u_0 [m/s^4])")
    width = max([14] + [len(label) for label in rows])
    print(f"{'method':{width}s} {'policy MSE':>11s} {'traj MSE':>10s} | {'paper policy':>12s} {'paper traj':>10s} |"
          f" {'MSE s':>8s} {'MSE v':>8s} {'MSE a':>8s} {'MSE j':>8s}")
    for label, r in rows.items():
        pp = PAPER_TABLE1[r["backend"]]
        ptraj = "-" if pp["traj_mse"] is None else f"{pp['traj_mse']:.2f}"
        print(f"{label:{width}s} {r['policy_mse']:11.3f} {r['traj_mse']:10.4f} | {pp['policy_mse']:12.2f} "
              f"{ptraj:>10s} |"
              f" {r['traj_mse_s']:8.4f} {r['traj_mse_v']:8.4f} {r['traj_mse_a']:8.4f} {r['traj_mse_j']:8.4f}")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            fh.write(dumps({"test": data.identity, "results": rows, "paper": PAPER_TABLE1}, indent=1))
    return 0
