"""The OCP configuration: one frozen, validated dataclass carrying every constant of the MPC.

The defaults equal ``params/ocp.yaml`` (a test checks that the two agree). Units are SI throughout:
m, m/s, m/s^2, m/s^3, s.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from pathlib import Path
from typing import Any, Mapping

import yaml


@dataclasses.dataclass(frozen=True)
class OcpConfig:
    """Constants of the longitudinal OCP (DESIGN.md section 3).

    Why these defaults: ``t_d = 0.2`` s with ``horizon = 30`` gives a 6 s look-ahead, about the
    paper's scenario length; the bounds are those of a comfortable highway ACC (3 m/s^2 up, 5 m/s^2
    down, 4 m/s^3 jerk); ``t_brake = 1.0`` s is a 1 s time gap at equal speeds and ``d_min = 2.5`` m
    the standstill gap; ``a_brake = 5.0`` equals the braking bound |a_min|. The weights give a
    ~1.5 m/s^2 acceleration from standstill and a smooth approach to a lower speed limit.
    """

    horizon: int = 30
    t_d: float = 0.2
    gamma: float = 0.98
    w_a: float = 1.0
    w_j: float = 0.5
    w_u: float = 0.05
    w_s: float = 0.3
    w_slack_dist: float = 1.0e4
    w_slack_a_terminal: float = 1.0e2
    v_min: float = 0.0
    v_max: float = 36.0
    a_min: float = -5.0
    a_max: float = 3.0
    j_min: float = -4.0
    j_max: float = 4.0
    d_min: float = 2.5
    t_brake: float = 1.0
    a_brake: float = 5.0
    t_acc: float = 1.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name == "horizon":
                if isinstance(value, bool) or not isinstance(value, int):
                    raise ValueError(f"OcpConfig.horizon must be an int, got {value!r}")
                if not 2 <= value <= 200:
                    raise ValueError(f"OcpConfig.horizon must be in [2, 200], got {value}")
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"OcpConfig.{f.name} must be a number, got {value!r}")
            if not math.isfinite(value):
                raise ValueError(f"OcpConfig.{f.name} must be finite, got {value}")
            object.__setattr__(self, f.name, float(value))
        positive = ("t_d", "w_a", "w_j", "w_u", "w_s", "w_slack_dist", "w_slack_a_terminal",
                    "d_min", "a_brake")
        for name in positive:
            if getattr(self, name) <= 0.0:
                raise ValueError(f"OcpConfig.{name} must be > 0, got {getattr(self, name)}")
        for name in ("t_brake", "t_acc"):
            if getattr(self, name) < 0.0:
                raise ValueError(f"OcpConfig.{name} must be >= 0, got {getattr(self, name)}")
        if not 0.0 < self.gamma <= 1.0:
            raise ValueError(f"OcpConfig.gamma must be in (0, 1], got {self.gamma}")
        if self.v_min < 0.0:
            # s must be non-decreasing for the crossing-stage decomposition of the speed limit.
            raise ValueError(f"OcpConfig.v_min must be >= 0 (no reversing), got {self.v_min}")
        for lo, hi in (("v_min", "v_max"), ("a_min", "a_max"), ("j_min", "j_max")):
            if not getattr(self, lo) < getattr(self, hi):
                raise ValueError(f"OcpConfig.{lo} must be < OcpConfig.{hi}, got "
                                 f"{getattr(self, lo)} >= {getattr(self, hi)}")
        if not (self.a_min <= 0.0 <= self.a_max and self.j_min <= 0.0 <= self.j_max):
            raise ValueError("OcpConfig.a_min/a_max and j_min/j_max must bracket 0 "
                             "(a_N = 0 and standstill must be admissible)")

    @property
    def n_states(self) -> int:
        """Number of states [s, v, a, j]."""
        return 4

    def to_dict(self) -> dict[str, Any]:
        """Plain dict of all fields (YAML/JSON friendly)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "OcpConfig":
        """Build from a mapping; unknown keys raise ``ValueError`` listing the valid ones."""
        return config_from_mapping(cls, data)

    @classmethod
    def from_yaml(cls, path: str | Path) -> "OcpConfig":
        """Read a YAML file, either flat or in ROS form ``/node: ros__parameters: {...}``."""
        with open(path, encoding="utf-8") as fh:
            data = yaml.safe_load(fh) or {}
        if not isinstance(data, dict):
            raise ValueError(f"OcpConfig.from_yaml: {path} does not hold a mapping")
        data = _unwrap_ros_params(data)
        if "ocp" in data and isinstance(data["ocp"], dict):
            data = data["ocp"]
        return cls.from_dict(data)

    def config_hash(self) -> str:
        """Stable short hash of the configuration (used to tag datasets and checkpoints)."""
        blob = json.dumps(self.to_dict(), sort_keys=True).encode()
        return hashlib.sha256(blob).hexdigest()[:16]


def config_from_mapping(cls: Any, data: Mapping[str, Any]) -> Any:
    """``cls(**data)`` for a config dataclass; unknown keys raise ``ValueError`` naming them and the
    valid fields (the one check every component's ``from_dict``/``from_yaml`` uses)."""
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ValueError(f"{cls.__name__}: unknown field(s) {unknown}; valid fields: {sorted(names)}")
    return cls(**dict(data))


def _unwrap_ros_params(data: dict) -> dict:
    """Strip ``/node_name: ros__parameters:`` nesting if present."""
    if len(data) == 1:
        (value,) = data.values()
        if isinstance(value, dict) and "ros__parameters" in value:
            return dict(value["ros__parameters"])
    if "ros__parameters" in data:
        return dict(data["ros__parameters"])
    return data
