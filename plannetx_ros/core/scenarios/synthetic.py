"""Seeded generators of the paper's synthetic closed-loop scenarios.

Kinds (paper section 4, "Closed-loop performance"):

- ``braking``: an IDM lead ahead whose desired speed drops at a sampled time, so it decelerates
  (up to a sampled braking bound of 2..5 m/s^2, never beyond the ego's ``|a_min|``).
- ``speed_limit_down`` / ``speed_limit_up``: the limit changes at a sampled position ahead;
  with probability 1/2 an IDM lead (which obeys the limits) drives ahead.
- ``cut_in``: a car in the adjacent lane at a uniformly sampled speed enters the ego lane in front
  of the ego at a sampled time, becoming the new lead; optionally a farther lead ahead.

Positions are along the lane in m (road frame), the ego's ``s`` is its front bumper, a car's ``s0``
its rear bumper. Durations are uniform in [5, 8] s (mean 6.5 s, the paper's average).
"""
from __future__ import annotations

import zlib
from typing import Optional

import numpy as np

from ..config import OcpConfig
from ..types import SpeedLimit
from .idm import IdmParams
from .scenario import Scenario, TrafficCar

SCENARIO_KINDS: tuple[str, ...] = ("braking", "speed_limit_down", "speed_limit_up", "cut_in")
def _rng(kind: str, seed: int) -> np.random.Generator:
    return np.random.default_rng([int(seed), zlib.crc32(kind.encode())])


def make_scenario(kind: str, seed: int = 0, cfg: Optional[OcpConfig] = None) -> Scenario:
    """The scenario ``kind`` (one of ``SCENARIO_KINDS``) for ``seed`` (int >= 0); deterministic."""
    if kind not in SCENARIO_KINDS:
        raise ValueError(f"unknown scenario kind {kind!r}; valid kinds: {', '.join(SCENARIO_KINDS)}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"scenario seed must be an int >= 0, got {seed!r}")
    cfg = cfg or OcpConfig()
    rng = _rng(kind, int(seed))
    duration = float(np.round(rng.uniform(5.0, 8.0), 1))
    v_top = min(33.0, cfg.v_max)
    b_max = min(5.0, -cfg.a_min)
    if kind == "braking":
        v0 = rng.uniform(15.0, 28.0)
        v_lead = float(np.clip(v0 + rng.uniform(-2.0, 2.0), 5.0, v_top))
        gap = cfg.d_min + v0 * rng.uniform(1.2, 2.2)
        idm = IdmParams(v_des=v_lead, b_max=rng.uniform(2.0, b_max), b_comf=3.0)
        t_b = rng.uniform(0.5, 2.0)
        lead = TrafficCar("lead", s0=gap, v0=v_lead, idm=idm,
                          v_des_schedule=((t_b, v_lead * rng.uniform(0.1, 0.5)),), obeys_speed_limit=False)
        cars = (lead,)
        limit = SpeedLimit(v_top, v_top)
        desc = f"lead {gap:.0f} m ahead at {v_lead:.1f} m/s brakes (<= {idm.b_max:.1f} m/s^2) from t={t_b:.1f} s"
    elif kind in ("speed_limit_down", "speed_limit_up"):
        if kind == "speed_limit_down":
            v0 = rng.uniform(20.0, 30.0)
            v1 = min(v_top, v0 + rng.uniform(0.0, 3.0))
            v2 = rng.uniform(8.0, v0 - 6.0)
            s_change = rng.uniform(40.0, 110.0)
        else:
            v0 = rng.uniform(8.0, 18.0)
            v1 = min(v_top, v0 + rng.uniform(0.0, 2.0))
            v2 = rng.uniform(v1 + 6.0, v_top)
            s_change = rng.uniform(10.0, 60.0)
        limit = SpeedLimit(v1, v2, s_change)
        cars = ()
        if rng.uniform() < 0.5:
            gap = rng.uniform(60.0, 110.0)
            v_l = min(v1, rng.uniform(0.8, 1.0) * v1)
            cars = (TrafficCar("lead", s0=gap, v0=v_l, idm=IdmParams(v_des=v_top)),)
        desc = f"speed limit {v1:.1f} -> {v2:.1f} m/s at s={s_change:.0f} m" + (", IDM lead ahead" if cars else "")
    else:  # cut_in
        v0 = rng.uniform(15.0, 28.0)
        t_cut = rng.uniform(0.5, 2.0)
        while True:  # sample until the gap at the cut-in is positive with a margin (crash not inevitable)
            v_c = rng.uniform(0.6, 1.0) * v0
            gap0 = rng.uniform(15.0, 45.0)
            if gap0 + (v_c - v0) * t_cut >= cfg.d_min + 8.0:
                break
        cutter = TrafficCar("cut_in", s0=gap0, v0=v_c, idm=IdmParams(v_des=v_c), lane="adjacent",
                            cut_in_time=t_cut, obeys_speed_limit=False)
        cars = (cutter,)
        if rng.uniform() < 0.5:
            cars = (TrafficCar("lead", s0=gap0 + rng.uniform(40.0, 80.0), v0=v0, idm=IdmParams(v_des=v0),
                               obeys_speed_limit=False),) + cars
        limit = SpeedLimit(v_top, v_top)
        desc = f"car at {v_c:.1f} m/s cuts in {gap0:.0f} m ahead at t={t_cut:.1f} s"
    return Scenario(name=f"{kind}_{int(seed)}", kind=kind, seed=int(seed), duration_s=duration,
                    ego_x0=(0.0, float(v0), 0.0, 0.0), cars=cars, speed_limit=limit, description=desc)


def parse_scenario(name: str, seed: Optional[int] = None, cfg: Optional[OcpConfig] = None) -> Scenario:
    """``"braking"`` (with ``seed``, default 0) or ``"braking_3"`` (seed in the name) -> Scenario."""
    if name in SCENARIO_KINDS:
        return make_scenario(name, 0 if seed is None else seed, cfg)
    kind, _, tail = name.rpartition("_")
    if kind in SCENARIO_KINDS and tail.isdigit():
        if seed is not None and seed != int(tail):
            raise ValueError(f"scenario {name!r} names seed {tail} but seed={seed} was given")
        return make_scenario(kind, int(tail), cfg)
    raise ValueError(f"unknown scenario {name!r}; valid: {', '.join(SCENARIO_KINDS)} (optionally '_<seed>')")


def builtin_suite(n_per_kind: int = 1, seed: int = 0, cfg: Optional[OcpConfig] = None) -> list[Scenario]:
    """``n_per_kind`` scenarios of every kind, seeds ``seed .. seed + n_per_kind - 1``."""
    return [make_scenario(k, seed + i, cfg) for k in SCENARIO_KINDS for i in range(n_per_kind)]
