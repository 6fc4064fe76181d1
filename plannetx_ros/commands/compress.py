"""`plannetx-ros compress RECIPE CHECKPOINT OUT`: a compressed artefact of a trained PlanNetX from a
recipe (``configs/compress/*.yaml``), reproducibly: the recipe's ``method`` picks the job.

  l1_structured  iterative l1-structured pruning with fine-tuning (core/learning/structured_prune.py)
  int8           INT8 static quantization of the policy, calibrated on a data split (core/learning/quantize.py)
  fp16           FP16 weights and activations of the policy (core/learning/quantize.py)

An existing OUT is refused unless ``--overwrite``, and even then only a compressed artefact this
command wrote (its ``.json`` sidecar is replaced with it).
"""
from __future__ import annotations

import argparse
import json


def register(p: argparse.ArgumentParser) -> None:
    p.add_argument("recipe", help="recipe YAML, e.g. configs/compress/plannetx_pruned.yaml")
    p.add_argument("checkpoint", help="source checkpoint (a float PlanNetX, e.g. plannetx_ros/models/plannetx.pt)")
    p.add_argument("out", help="output artefact (.pt); a .json sidecar is written beside it")
    p.add_argument("--overwrite", action="store_true", help="replace OUT if this command wrote it")
    p.set_defaults(func=run)


def check_out(out: str, overwrite: bool) -> None:
    """Refuse an existing OUT (or sidecar) unless --overwrite and it is a compressed artefact of ours."""
    from pathlib import Path

    path = Path(out)
    side = path.with_suffix(".json")
    if path.suffix != ".pt":
        raise ValueError(f"OUT must end in .pt, got {out}")
    if not path.exists() and not side.exists():
        return
    if not overwrite:
        raise ValueError(f"{path if path.exists() else side} exists; pass --overwrite to replace it")
    try:
        with open(side, encoding="utf-8") as fh:
            ours = isinstance(json.load(fh).get("compression"), dict)
    except (OSError, ValueError):
        ours = False
    if not ours:
        raise ValueError(f"{path} was not written by `plannetx-ros compress` (no compression record in {side}); "
                         "refusing to overwrite it")


def run(args: argparse.Namespace) -> int:
    from ..core.learning.compress_recipe import CompressRecipe

    recipe = CompressRecipe.from_yaml(args.recipe)
    check_out(args.out, args.overwrite)
    from pathlib import Path

    if not Path(args.checkpoint).is_file():
        raise ValueError(f"checkpoint {args.checkpoint} does not exist")
    if recipe.method == "l1_structured":
        from ..core.learning.structured_prune import prune_stages

        stages = list(recipe.stages)

        def show(rec: dict) -> None:
            stage = f"stage {rec['stage']} " if len(stages) > 1 else ""
            print(f"{stage}step {rec['step']} width {rec['width']} epoch {rec['epoch']} train {rec['train_loss']:.4g} "
                  f"val traj_mse {rec['val_traj_mse']:.4g} policy_mse {rec['val_policy_mse']:.4g}", flush=True)

        summary = prune_stages(args.checkpoint, args.out, stages, on_epoch=show)
    else:
        from ..core.learning.quantize import quantize_checkpoint

        summary = quantize_checkpoint(args.checkpoint, args.out, recipe.stages[0])
    print(json.dumps(summary, indent=1, default=str))
    return 0
