"""Equivalent planning problems made to look the same: the canonical form every learned backend plans.

Closed loop hands a planner problems that training never draws although they are ordinary ones. Each
rule below replaces a problem by one with exactly the same feasible set and optimum of the OCP
(DESIGN.md section 3), so the MPC's answer is unchanged and a learned model sees the form it was
trained on:

- a speed-limit change at or behind the ego (``s_change <= s_0``): s is non-decreasing, so only
  ``v_max_2`` is ever in force -> ``(v_max_2, v_max_2, inf)``;
- a change the ego cannot reach within the horizon, or one between equal limits -> ``(v_max_1,
  v_max_1, inf)``;
- limits above ``cfg.v_max``: the box ``v <= v_max`` already binds -> capped at ``cfg.v_max``;
- a lead so far ahead that its safety-distance row cannot be active at any stage for any speed the
  ego can reach -> no lead.

What the ego can reach is bounded from above without solving: its speed never exceeds
``v_reach = max(v_0, v_max) + max(a_0, 0) t_a + 0.5 j_up t_a^2`` (``t_a``: time for the box ``a_max``
and a jerk of at most ``max(j_0, j_max)`` to matter is bounded by the horizon), and its position
``s_0 + v_reach t_k``. Both are loose on purpose: a rule applies only where it is exact.
"""
from __future__ import annotations

import math

import numpy as np

from .config import OcpConfig
from .constraints import safety_distance
from .types import PlanningProblem, SpeedLimit


def reach_bounds(problem: PlanningProblem, cfg: OcpConfig) -> tuple[float, np.ndarray]:
    """(upper bound of the speed [m/s], upper bound (N+1,) of the position [m] at every stage)."""
    s0, v0, a0, j0 = (float(x) for x in problem.x0)
    t_h = cfg.horizon * cfg.t_d
    j_up = max(j0, cfg.j_max, 0.0)
    a_up = min(max(a0, 0.0) + j_up * t_h, max(a0, cfg.a_max, 0.0))
    v_reach = max(v0, cfg.v_max) + a_up * t_h
    t = np.arange(cfg.horizon + 1) * cfg.t_d
    return v_reach, s0 + v_reach * t


def canonical_problem(problem: PlanningProblem, cfg: OcpConfig) -> PlanningProblem:
    """The canonical form of ``problem`` (the same object when nothing applies); see the module docstring."""
    sl = problem.speed_limit
    s0 = float(problem.x0[0])
    v1, v2, sc = min(sl.v_max_1, cfg.v_max), min(sl.v_max_2, cfg.v_max), sl.s_change
    v_reach, s_reach = reach_bounds(problem, cfg)
    if not math.isfinite(sc) or v1 == v2:
        v2, sc = v1, math.inf
    elif sc <= s0:
        v1, sc = v2, math.inf
    elif sc > s_reach[-1]:
        v2, sc = v1, math.inf
    limit = SpeedLimit(v1, v2, sc)
    lead = problem.lead
    if lead is not None:
        # the row is inactive when the gap at every stage exceeds the largest safety distance the
        # ego could need there (at its largest speed) by a margin
        need = safety_distance(cfg, v_reach, lead[:, 1])
        if np.all(lead[:, 0] - s_reach >= need + 1.0):
            lead = None
    if lead is problem.lead and limit == sl:
        return problem
    return PlanningProblem(problem.x0, lead, limit)
