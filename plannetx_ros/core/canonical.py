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

What the ego can reach is bounded from above without solving. Its speed at the stages is at most
``cap = max(min(limit, v_max), v_over) + a_max t_d`` where ``limit`` is the speed limit in force over
the stages considered (``v_max_1`` before the change, the larger limit for the lead rule), ``v_over
= v_0 + (a_0^+ + j_0^+ t_d)^2 / (2 |j_min|)`` is the overshoot a start that is still accelerating
cannot avoid with the jerk box, and ``a_max t_d`` covers the motion between two stages; so
``s_k <= s_0 + cap t_k`` (plus 1 m). The two reach rules apply only to a start within the speed limit
in force (``v_0 <= v_max_1``); a test compares the MPC's plans of problems and their canonical forms.
"""
from __future__ import annotations

import math

import numpy as np

from .config import OcpConfig
from .constraints import safety_distance
from .types import PlanningProblem, SpeedLimit


def reach_bounds(problem: PlanningProblem, cfg: OcpConfig, limit: float) -> tuple[float, np.ndarray]:
    """(speed bound [m/s], position bound (N+1,) [m] per stage) of any plan whose stages keep to
    the speed limit ``limit`` [m/s] (see the module docstring)."""
    s0, v0, a0, j0 = (float(x) for x in problem.x0)
    v_over = v0 + (max(a0, 0.0) + max(j0, 0.0) * cfg.t_d) ** 2 / (2.0 * abs(cfg.j_min))
    cap = max(min(limit, cfg.v_max), v_over) + cfg.a_max * cfg.t_d
    t = np.arange(cfg.horizon + 1) * cfg.t_d
    return cap, s0 + cap * t + 1.0


def canonical_problem(problem: PlanningProblem, cfg: OcpConfig) -> PlanningProblem:
    """The canonical form of ``problem`` (the same object when nothing applies); see the module docstring."""
    sl = problem.speed_limit
    s0 = float(problem.x0[0])
    v1, v2, sc = min(sl.v_max_1, cfg.v_max), min(sl.v_max_2, cfg.v_max), sl.s_change
    # the reach rules only for a start within the speed limit: from above it, the least-violating plan
    # trades the exact penalty against the other rows (measured: removing an unreachable lead moved
    # such plans by up to 2.6 m)
    _, v0, a0, j0 = (float(x) for x in problem.x0)
    # a start from which the hard rows can be kept: no unavoidable overshoot of the limit, and the
    # braking can be released before v = 0 (the overshoot terms as in ``reach_bounds``, with a margin)
    up = (max(a0, 0.0) + max(j0, 0.0) * cfg.t_d) ** 2 / (2.0 * abs(cfg.j_min))
    down = (max(-a0, 0.0) + max(-j0, 0.0) * cfg.t_d) ** 2 / (2.0 * cfg.j_max)
    feasible = (v0 + up <= v1 - 0.1 and v0 >= down + 0.1 and cfg.a_min <= a0 <= cfg.a_max
                and cfg.j_min <= j0 <= cfg.j_max)
    if not math.isfinite(sc) or v1 == v2:
        v2, sc = v1, math.inf
    elif sc <= s0:
        v1, sc = v2, math.inf
    elif feasible and sc > reach_bounds(problem, cfg, v1)[1][-1]:   # unreachable under v_max_1
        v2, sc = v1, math.inf
    limit = SpeedLimit(v1, v2, sc)
    lead = problem.lead
    if lead is not None and feasible and not math.isfinite(sc):
        v_reach, s_reach = reach_bounds(problem, cfg, max(v1, v2))
        # the row is inactive when the gap at every stage exceeds the largest safety distance the
        # ego could need there (at its largest speed) by a margin
        need = safety_distance(cfg, v_reach, lead[:, 1])
        if np.all(lead[:, 0] - s_reach >= need + 1.0):
            lead = None
    if lead is problem.lead and limit == sl:
        return problem
    return PlanningProblem(problem.x0, lead, limit)
