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
from typing import Any

METHODS = ("l1_structured", "int8", "fp16")


def register(p: argparse.ArgumentParser) -> None:
    p.add_argument("recipe", help="recipe YAML, e.g. configs/compress/plannetx_pruned.yaml")
    p.add_argument("checkpoint", help="source checkpoint (a float PlanNetX, e.g. plannetx_ros/models/plannetx.pt)")
    p.add_argument("out", help="output artefact (.pt); a .json sidecar is written beside it")
    p.add_argument("--overwrite", action="store_true", help="replace OUT if this command wrote it")
    p.set_defaults(func=run)


def read_recipe(path: str) -> tuple[str, Any]:
    """(method, section) of a recipe YAML (for l1_structured the section may be a list of stages, run
    in sequence); ValueError naming what is wrong."""
    from pathlib import Path

    import yaml

    if not Path(path).is_file():
        raise ValueError(f"recipe {path} does not exist")
    try:
        with open(path, encoding="utf-8") as fh:
            data = yaml.safe_load(fh) or {}
    except yaml.YAMLError as exc:
        raise ValueError(f"recipe {path} is not valid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise ValueError(f"recipe {path} must be a mapping with 'method' and its section")
    method = data.get("method")
    if method not in METHODS:
        raise ValueError(f"recipe {path}: method must be one of {METHODS}, got {method!r}")
    section_name = "prune" if method == "l1_structured" else "quantize"
    section = data.get(section_name, {})
    stages = section_name == "prune" and isinstance(section, list)
    if stages and not (section and all(isinstance(s, dict) for s in section)):
        raise ValueError(f"recipe {path}: 'prune' must be a mapping or a non-empty list of mappings (stages)")
    if not stages and not isinstance(section, dict):
        raise ValueError(f"recipe {path}: {section_name!r} must be a mapping"
                         + (" or a list of mappings (stages)" if section_name == "prune" else ""))
    extra = sorted(set(data) - {"method", section_name})
    if extra:
        raise ValueError(f"recipe {path}: unknown key(s) {extra}; valid keys: ['method', {section_name!r}]")
    return method, section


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
            ours = "compression" in json.load(fh)
    except (OSError, ValueError):
        ours = False
    if not ours:
        raise ValueError(f"{path} was not written by `plannetx-ros compress` (no compression record in {side}); "
                         "refusing to overwrite it")


def run(args: argparse.Namespace) -> int:
    method, section = read_recipe(args.recipe)
    check_out(args.out, args.overwrite)
    from pathlib import Path

    if not Path(args.checkpoint).is_file():
        raise ValueError(f"checkpoint {args.checkpoint} does not exist")
    if method == "l1_structured":
        from ..core.learning.structured_prune import PruneConfig, prune_stages

        stages = [PruneConfig.from_dict(s) for s in (section if isinstance(section, list) else [section])]

        def show(rec: dict) -> None:
            stage = f"stage {rec['stage']} " if len(stages) > 1 else ""
            print(f"{stage}step {rec['step']} width {rec['width']} epoch {rec['epoch']} train {rec['train_loss']:.4g} "
                  f"val traj_mse {rec['val_traj_mse']:.4g} policy_mse {rec['val_policy_mse']:.4g}", flush=True)

        summary = prune_stages(args.checkpoint, args.out, stages, on_epoch=show)
    else:
        from ..core.learning.quantize import QuantizeConfig, quantize_checkpoint

        qcfg = QuantizeConfig.from_dict({"mode": method, **section})
        summary = quantize_checkpoint(args.checkpoint, args.out, qcfg)
    print(json.dumps(summary, indent=1, default=str))
    return 0
