"""Input features and their min-max normalisation, with ranges derived from the OCP bounds (numpy only).

The learned models see shift-invariant features: every position is taken relative to the ego
position, so a model trained with s_0 = 0 plans from any s_0. The features are a fixed function of
the paper's inputs (x_k, p_k, t_k); they are differentiable in x_k, so the state-trajectory loss
backpropagates through them.

Stage features (PlanNetX policy input at stage k), ``STAGE_FEATURES``:
  v_k, a_k, j_k                       ego speed [m/s], acceleration [m/s^2], jerk [m/s^3]
  gap_k = s_lead_k - s_k              [m]
  v_lead_k, a_lead_k                  [m/s], [m/s^2]
  v_max_1, v_max_2                    [m/s]
  d_change_k = clip(s_change - s_k)   [m], clipped to [D_CHANGE_MIN, D_CHANGE_MAX] (inf -> max)
  t_k = k t_d                         [s]

Each feature f is mapped to 2 (f - lo) / (hi - lo) - 1, i.e. [-1, 1] over the OCP range.
"""
from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from ..config import OcpConfig

STAGE_FEATURES = ("v", "a", "j", "gap", "v_lead", "a_lead", "v_max_1", "v_max_2", "d_change", "t")
N_STAGE = len(STAGE_FEATURES)
D_CHANGE_MIN = -50.0   # m: beyond this behind the ego, a passed change looks the same
D_CHANGE_MAX = 200.0   # m: farther ahead than 6 s at v_max; +inf (no change) maps here
GAP_MAX = 150.0        # m: largest sampled initial gap


@dataclasses.dataclass(frozen=True)
class MinMaxNormalizer:
    """Per-feature ranges: ``lo`` and ``hi`` tuples, one entry per name in ``names``."""

    names: tuple[str, ...]
    lo: tuple[float, ...]
    hi: tuple[float, ...]

    def __post_init__(self) -> None:
        if not (len(self.names) == len(self.lo) == len(self.hi)):
            raise ValueError("MinMaxNormalizer: names, lo and hi must have the same length")
        for n, a, b in zip(self.names, self.lo, self.hi):
            if not b > a:
                raise ValueError(f"MinMaxNormalizer.hi must exceed lo for feature {n!r}, got [{a}, {b}]")

    @property
    def scale(self) -> np.ndarray:
        """Multiplier (F,): 2 / (hi - lo)."""
        return 2.0 / (np.asarray(self.hi) - np.asarray(self.lo))

    @property
    def offset(self) -> np.ndarray:
        """Offset (F,): normalised = f * scale + offset."""
        return -np.asarray(self.lo) * self.scale - 1.0

    def apply(self, f: np.ndarray) -> np.ndarray:
        """Normalise features (..., F)."""
        return f * self.scale + self.offset

    def to_dict(self) -> dict[str, Any]:
        return {"names": list(self.names), "lo": list(self.lo), "hi": list(self.hi)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "MinMaxNormalizer":
        return cls(tuple(d["names"]), tuple(float(x) for x in d["lo"]), tuple(float(x) for x in d["hi"]))


def stage_normalizer(cfg: OcpConfig) -> MinMaxNormalizer:
    """Ranges of the stage features from the OCP bounds (the paper's min-max normalisation)."""
    horizon_t = cfg.horizon * cfg.t_d
    ranges = {
        "v": (cfg.v_min, cfg.v_max), "a": (cfg.a_min, cfg.a_max), "j": (cfg.j_min, cfg.j_max),
        "gap": (0.0, GAP_MAX + cfg.v_max * horizon_t),
        "v_lead": (cfg.v_min, cfg.v_max), "a_lead": (cfg.a_min, cfg.a_max),
        "v_max_1": (cfg.v_min, cfg.v_max), "v_max_2": (cfg.v_min, cfg.v_max),
        "d_change": (D_CHANGE_MIN, D_CHANGE_MAX), "t": (0.0, horizon_t),
    }
    return MinMaxNormalizer(STAGE_FEATURES, tuple(ranges[n][0] for n in STAGE_FEATURES),
                            tuple(ranges[n][1] for n in STAGE_FEATURES))


def state_scale(cfg: OcpConfig) -> np.ndarray:
    """Range (4,) of [s, v, a, j] over a plan (for normalised trajectory errors)."""
    return np.array([GAP_MAX + cfg.v_max * cfg.horizon * cfg.t_d, cfg.v_max - cfg.v_min,
                     cfg.a_max - cfg.a_min, cfg.j_max - cfg.j_min])


def control_scale(cfg: OcpConfig) -> float:
    """Snap [m/s^4] that the network's unit output stands for: a full jerk swing in one step."""
    return (cfg.j_max - cfg.j_min) / cfg.t_d
