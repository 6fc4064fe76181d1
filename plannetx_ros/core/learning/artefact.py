"""What every compressed artefact (pruned, int8, fp16 checkpoints and ONNX files) shares: the
OcpConfig check that refuses a model made for another OCP, and the source file's identity."""
from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any, Optional

from ..config import OcpConfig


def file_sha256(path: str | Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def check_ocp_config(meta: dict[str, Any], cfg: Optional[OcpConfig], path: str | Path) -> OcpConfig:
    """The OcpConfig stored in an artefact's metadata (``ocp_config`` dict, ``ocp_config_hash``);
    ValueError if it is missing, inconsistent with its hash, or another than ``cfg``."""
    try:
        ck_cfg = OcpConfig.from_dict(meta["ocp_config"])
        stored = str(meta["ocp_config_hash"])
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"{path}: no valid OcpConfig in its metadata ({exc})") from None
    if ck_cfg.config_hash() != stored:
        raise ValueError(f"{path}: stored OcpConfig does not match its hash (corrupt)")
    if cfg is not None and cfg.config_hash() != stored:
        diff = {k: (v, getattr(cfg, k)) for k, v in ck_cfg.to_dict().items() if getattr(cfg, k) != v}
        raise ValueError(f"{path} was made for OcpConfig hash {stored}, not {cfg.config_hash()} (differing fields, "
                         f"artefact vs requested: {diff}); compress a model trained for this OcpConfig")
    return ck_cfg
