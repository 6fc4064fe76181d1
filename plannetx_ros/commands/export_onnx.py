"""`plannetx-ros export-onnx CHECKPOINT OUT`: a PlanNetX checkpoint as an ONNX graph (the whole
roll-out, or the policy alone), checked with ``onnx.checker``, with the checkpoint's metadata
(OcpConfig and its hash, normaliser, model arguments) in its ``metadata_props``, and compared with
the torch model on random inputs before it is reported written.

An existing OUT is refused unless ``--overwrite``, and even then only an ONNX file this command wrote.
"""
from __future__ import annotations

import argparse
import json


def register(p: argparse.ArgumentParser) -> None:
    p.add_argument("checkpoint", help="PlanNetX checkpoint (.pt), e.g. plannetx_ros/models/plannetx.pt")
    p.add_argument("out", help="output ONNX file (.onnx)")
    p.add_argument("--what", choices=("rollout", "policy"), default="rollout",
                   help="rollout: (x0, P[, u0_min]) -> (X, U), the whole plan (u0_min: the first control's stop bound, "
                   "an input where the model projects its controls); policy: normalised stage features -> control")
    p.add_argument("--dtype", choices=("float64", "mixed", "float32"), default="float64",
                   help="float64 (default: equal to torch to ~1e-11); mixed: float64 states, float32 policy; float32")
    p.add_argument("--ocp", default=None, help="OcpConfig YAML the checkpoint must match (default: its own)")
    p.add_argument("--overwrite", action="store_true", help="replace OUT if this command wrote it")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ..core.config import OcpConfig
    from ..core.learning.onnx_export import compare_with_torch, export_onnx, read_metadata

    out = Path(args.out)
    if out.suffix != ".onnx":
        raise ValueError(f"OUT must end in .onnx, got {out}")
    if out.exists():
        if not args.overwrite:
            raise ValueError(f"{out} exists; pass --overwrite to replace it")
        read_metadata(out)  # ValueError unless it is one of ours
    if not Path(args.checkpoint).is_file():
        raise ValueError(f"checkpoint {args.checkpoint} does not exist")
    cfg = OcpConfig.from_yaml(args.ocp) if args.ocp else None
    meta = export_onnx(args.checkpoint, out, what=args.what, dtype=args.dtype, cfg=cfg)
    diff = compare_with_torch(args.checkpoint, out)
    print(json.dumps({"out": str(out), "bytes": out.stat().st_size, "what": meta["what"], "dtype": meta["dtype"],
                      "ocp_config_hash": meta["ocp_config_hash"], "onnx_vs_torch_max_abs": diff}, indent=1))
    return 0
