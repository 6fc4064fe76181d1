"""Self-describing checkpoints: weights plus everything needed to rebuild and trust them.

A checkpoint (``torch.save`` of a plain dict, loadable with ``weights_only=True``) holds:
``format``, ``backend`` (plannetx | plannetx_enc | bc | plannetx_lu), ``model_class``,
``model_args``, ``state_dict`` (float32), ``normalizer`` (feature names and min-max ranges),
``ocp_config`` and ``ocp_config_hash``, ``dataset`` (identity of the train/val/test data),
``train_config``, ``metrics`` (validation and test), ``created``.
Loading for another OcpConfig raises ``ValueError``: a model imitates one specific OCP.
"""
from __future__ import annotations

import datetime
import json
import logging
from pathlib import Path
from typing import Any, Optional

import torch
from torch import nn

from ..config import OcpConfig
from .models import build_model, model_args
from .normalize import stage_normalizer

log = logging.getLogger(__name__)

FORMAT = "plannetx_ros.checkpoint/1"
BACKENDS = ("plannetx", "plannetx_enc", "bc", "plannetx_lu")


def make_payload(model: nn.Module, backend: str, cfg: OcpConfig, *, dataset: Optional[dict] = None,
                 train_config: Optional[dict] = None, metrics: Optional[dict] = None) -> dict[str, Any]:
    """The checkpoint dict of a model (weights copied to float32 CPU tensors)."""
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    state = {k: v.detach().to("cpu", torch.float32).clone() for k, v in model.state_dict().items()}
    return {
        "format": FORMAT, "backend": backend, "model_class": type(model).__name__,
        "model_args": model_args(model), "state_dict": state,
        "normalizer": stage_normalizer(cfg).to_dict(), "ocp_config": cfg.to_dict(),
        "ocp_config_hash": cfg.config_hash(), "dataset": dataset or {}, "train_config": train_config or {},
        "metrics": metrics or {}, "created": datetime.datetime.now(datetime.timezone.utc).isoformat(),
    }


def save_checkpoint(path: str | Path, payload: dict[str, Any], sidecar: bool = True) -> Path:
    """Write a checkpoint atomically; with ``sidecar`` also ``<path>.json`` holding the metadata."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(payload, tmp)
    tmp.replace(path)
    if sidecar:
        meta = {k: v for k, v in payload.items() if k != "state_dict"}
        with open(path.with_suffix(".json"), "w", encoding="utf-8") as fh:
            json.dump(meta, fh, indent=1, default=str)
    return path


def read_checkpoint(path: str | Path) -> dict[str, Any]:
    """The raw checkpoint dict (no model built); ValueError if it is not one of ours."""
    path = Path(path)
    if not path.exists():
        raise ValueError(f"checkpoint {path} does not exist")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # corrupt or foreign file
        raise ValueError(f"checkpoint {path} is unreadable: {exc}") from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise ValueError(f"checkpoint {path} is not a {FORMAT} file")
    return payload


def load_checkpoint(path: str | Path, cfg: Optional[OcpConfig] = None) -> tuple[nn.Module, dict[str, Any]]:
    """Rebuild the model (eval mode) and return (model, payload).

    ``cfg``: the OcpConfig the caller plans with; a checkpoint made for another one is refused with
    a ``ValueError`` naming both hashes. Without ``cfg`` the checkpoint's own config is used.
    """
    payload = read_checkpoint(path)
    ck_cfg = OcpConfig.from_dict(payload["ocp_config"])
    if ck_cfg.config_hash() != payload["ocp_config_hash"]:
        raise ValueError(f"checkpoint {path}: stored OcpConfig does not match its hash (corrupt)")
    if cfg is not None and cfg.config_hash() != ck_cfg.config_hash():
        diff = {k: (v, getattr(cfg, k)) for k, v in ck_cfg.to_dict().items() if getattr(cfg, k) != v}
        raise ValueError(f"checkpoint {path} was trained for OcpConfig hash {ck_cfg.config_hash()}, not "
                         f"{cfg.config_hash()} (differing fields, checkpoint vs requested: {diff}); "
                         "train a model for this OcpConfig")
    model = build_model(payload["model_class"], ck_cfg, payload["model_args"])
    state = {k: v for k, v in payload["state_dict"].items() if k not in ("a_d", "b_d")}  # early files had them
    for key in ("look_scale", "look_offset"):  # files from before the look-ahead option (empty buffers)
        if key not in state and hasattr(model, key) and getattr(model, key).numel() == 0:
            state[key] = getattr(model, key)
    model.load_state_dict(state)
    model.eval()
    return model, payload
