"""A compression recipe (``configs/compress/*.yaml``): its method and the config of each stage, read in one
place for `plannetx-ros compress` and for the compress rounds of a training recipe (``recipe.py``).

The file is a mapping ``{method: l1_structured, prune: {...}}`` (``prune`` may be a list of stages, each
run on the previous one's result) or ``{method: int8 | fp16, quantize: {...}}``; the sections are the
fields of ``PruneConfig`` (structured_prune.py) and ``QuantizeConfig`` (quantize.py).
"""
from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import yaml

from .quantize import QuantizeConfig
from .structured_prune import PruneConfig

METHODS = ("l1_structured", "int8", "fp16")


@dataclasses.dataclass(frozen=True)
class CompressRecipe:
    """A parsed compression recipe. stages: ``PruneConfig`` per stage (l1_structured, in the order they
    run) or one ``QuantizeConfig`` (int8, fp16)."""

    path: str
    method: str
    stages: tuple

    @classmethod
    def from_yaml(cls, path: str | Path) -> "CompressRecipe":
        """Read and validate; ValueError naming the file and what is wrong (a stage's bad field included)."""
        p = Path(path)
        if not p.is_file():
            raise ValueError(f"recipe {p} does not exist")
        try:
            with open(p, encoding="utf-8") as fh:
                data = yaml.safe_load(fh) or {}
        except yaml.YAMLError as exc:
            raise ValueError(f"recipe {p} is not valid YAML: {exc}") from None
        if not isinstance(data, dict):
            raise ValueError(f"recipe {p} must be a mapping with 'method' and its section")
        method = data.get("method")
        if method not in METHODS:
            raise ValueError(f"recipe {p}: method must be one of {METHODS}, got {method!r}")
        section_name = "prune" if method == "l1_structured" else "quantize"
        extra = sorted(set(data) - {"method", section_name})
        if extra:
            raise ValueError(f"recipe {p}: unknown key(s) {extra}; valid keys: ['method', {section_name!r}]")
        section = data.get(section_name, {})
        staged = section_name == "prune" and isinstance(section, list)
        if staged and not (section and all(isinstance(s, dict) for s in section)):
            raise ValueError(f"recipe {p}: 'prune' must be a mapping or a non-empty list of mappings (stages)")
        if not staged and not isinstance(section, dict):
            raise ValueError(f"recipe {p}: {section_name!r} must be a mapping"
                             + (" or a list of mappings (stages)" if section_name == "prune" else ""))
        return cls.from_records(str(path), method, section if staged else [section])

    @classmethod
    def from_records(cls, path: str, method: str, stages: list) -> "CompressRecipe":
        """From the stage mappings (as in the file, or as ``records`` returns them); ValueError naming the
        file and the bad field."""
        if method not in METHODS:
            raise ValueError(f"recipe {path}: method must be one of {METHODS}, got {method!r}")
        try:
            if method == "l1_structured":
                configs: tuple = tuple(PruneConfig.from_dict(s) for s in stages)
            else:
                configs = tuple(QuantizeConfig.from_dict({**s, "mode": method}) for s in stages)
        except (ValueError, TypeError) as exc:   # TypeError: a field of the wrong type compared in a check
            raise ValueError(f"recipe {path}: {exc}") from None
        return cls(str(path), method, configs)

    def data_folders(self) -> list[str]:
        """The dataset split folders the stages read (fine-tuning, validation, calibration), in order."""
        out: list[str] = []
        for stage in self.stages:
            for f in dataclasses.fields(stage):
                val = getattr(stage, f.name)
                if f.name.endswith("_data") and isinstance(val, str):
                    out += [d.strip() for d in val.split(",") if d.strip() and d.strip() not in out]
        return out

    def records(self) -> list[dict[str, Any]]:
        """Each stage's config as the artefact's compression record stores it (``recipe``)."""
        return [dataclasses.asdict(s) for s in self.stages]
