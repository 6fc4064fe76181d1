"""Registry of planner backends: ``make_planner(name, cfg)`` and ``available_planners()``.

Backends register a factory by dotted path so that importing the registry never imports torch
or builds a solver; learned backends register here too (nodes must not hard-code names).
"""
from __future__ import annotations

import dataclasses
import importlib
from typing import Any, Callable, Optional

from ..config import OcpConfig
from .base import Planner


@dataclasses.dataclass(frozen=True)
class _Entry:
    factory: str  # "module:function", called as factory(cfg, **kwargs)
    description: str


_REGISTRY: dict[str, _Entry] = {}


def register_planner(name: str, factory: str, description: str = "") -> None:
    """Register a backend; ``factory`` is ``"package.module:callable"`` taking (cfg, **kwargs)."""
    if not name or not name.replace("_", "").isalnum():
        raise ValueError(f"planner name must be a non-empty identifier, got {name!r}")
    if ":" not in factory:
        raise ValueError(f"factory must be 'module:callable', got {factory!r}")
    _REGISTRY[name] = _Entry(factory, description)


def available_planners() -> tuple[str, ...]:
    """Names accepted by :func:`make_planner`, sorted."""
    return tuple(sorted(_REGISTRY))


def describe_planners() -> dict[str, str]:
    """Name -> one-line description."""
    return {n: e.description for n, e in sorted(_REGISTRY.items())}


def make_planner(name: str, cfg: Optional[OcpConfig] = None, **kwargs: Any) -> Planner:
    """Build the backend ``name`` for ``cfg`` (default ``OcpConfig()``); expensive set-up happens here."""
    if name not in _REGISTRY:
        raise ValueError(f"unknown planner {name!r}; valid planners: {', '.join(available_planners())}")
    module_name, func_name = _REGISTRY[name].factory.split(":")
    factory: Callable[..., Planner] = getattr(importlib.import_module(module_name), func_name)
    return factory(cfg if cfg is not None else OcpConfig(), **kwargs)


register_planner("mpc", "plannetx_ros.core.planners.mpc:make_mpc",
                 "globally optimal MPC (Riccati interior point + branch-and-bound over the speed-limit crossing)")
register_planner("mpc_casadi", "plannetx_ros.core.planners.mpc:make_mpc_casadi",
                 "the same globally optimal MPC with CasADi (IPOPT) as the convex solver (reference, slower)")
register_planner("brake", "plannetx_ros.core.planners.fallback:make_brake",
                 "safe braking plan (the fallback of every backend)")
register_planner("plannetx", "plannetx_ros.core.planners.learned:make_plannetx",
                 "PlanNetX: learned stage-wise policy rolled out through the exact dynamics (shipped checkpoint)")
register_planner("plannetx_enc", "plannetx_ros.core.planners.learned:make_plannetx_enc",
                 "PlanNetXEnc: PlanNetX with a Transformer encoder over the parameter matrix")
register_planner("bc", "plannetx_ros.core.planners.learned:make_bc",
                 "behavioural cloning baseline (first control; plan = BC re-applied along its roll-out)")
register_planner("plannetx_lu", "plannetx_ros.core.planners.learned:make_plannetx_lu",
                 "PlanNetX trained on the control-trajectory loss L^u (the paper's ablation)")
register_planner("plannetx_safe", "plannetx_ros.core.planners.safe:make_plannetx_safe",
                 "a learned planner (default plannetx) behind a safety filter: learned plan if it passes the "
                 "OCP's rows, else the MPC, else the braking plan (time-budgeted)")
register_planner("plannetx_pruned", "plannetx_ros.core.planners.compressed:make_plannetx_pruned",
                 "PlanNetX after l1-structured pruning (90 % of the policy removed, fine-tuned), fused native roll-out")
register_planner("plannetx_int8", "plannetx_ros.core.planners.compressed:make_plannetx_int8",
                 "PlanNetX with an INT8 statically quantized policy (torch quantized kernels)")
register_planner("plannetx_fp16", "plannetx_ros.core.planners.compressed:make_plannetx_fp16",
                 "PlanNetX with the policy's weights and activations in FP16 (torch)")
register_planner("plannetx_onnx", "plannetx_ros.core.planners.compressed:make_plannetx_onnx",
                 "PlanNetX's whole roll-out exported to ONNX, run by onnxruntime")
