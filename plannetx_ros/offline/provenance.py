"""Provenance of a plan: which backend, which checkpoint (hash of its file) and which OcpConfig (its hash).

The planner node adds these to every ``planner/status``; the logger and ``replay`` gather them into
``metadata.yaml`` ``custom_data`` (``plannetx.backends``: JSON {backend: {checkpoint_hash, ocp_hash}};
``plannetx.ocp_hash``: the OcpConfig hashes, comma-separated).
"""
from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any, Mapping

from plannetx_ros.core.config import OcpConfig

PROVENANCE_KEYS = ("checkpoint_hash", "ocp_hash", "checkpoint")
_FILE_HASHES: dict[tuple[str, float, int], str] = {}


def file_hash(path: str | Path) -> str:
    """First 16 hex digits of the SHA-256 of a file (cached by path, mtime and size)."""
    p = Path(path)
    st = p.stat()
    key = (str(p.resolve()), st.st_mtime, st.st_size)
    if key not in _FILE_HASHES:
        h = hashlib.sha256()
        with open(p, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
        _FILE_HASHES[key] = h.hexdigest()[:16]
    return _FILE_HASHES[key]


def planner_provenance(planner: Any, cfg: OcpConfig) -> dict[str, str]:
    """{checkpoint_hash, ocp_hash, checkpoint} of a built backend ('' where it has no checkpoint)."""
    ck = getattr(planner, "checkpoint", None)
    out = {"checkpoint_hash": "", "ocp_hash": cfg.config_hash(), "checkpoint": ""}
    if ck:
        try:
            out["checkpoint_hash"] = file_hash(ck)
            out["checkpoint"] = Path(ck).name
        except OSError:
            out["checkpoint"] = str(ck)
    return out


def custom_data_from(backends: Mapping[str, Mapping[str, str]]) -> dict[str, str]:
    """``metadata.yaml`` custom_data entries from {backend: provenance}."""
    hashes = sorted({v.get("ocp_hash", "") for v in backends.values()} - {""})
    return {"plannetx.backends": json.dumps({b: dict(v) for b, v in sorted(backends.items())}, sort_keys=True),
            "plannetx.ocp_hash": ",".join(hashes)}
