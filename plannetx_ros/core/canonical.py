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
the stages considered (``v_max_1``; the lead rule applies only without a change ahead), ``v_over
= v_0 + (a_0^+ + j_0^+ t_d)^2 / (2 |j_min|)`` is the overshoot a start that is still accelerating
cannot avoid with the jerk box, and ``a_max t_d`` covers the motion between two stages; so
``s_k <= s_0 + cap t_k`` (plus 1 m). The two reach rules apply only to a start from which the hard rows
can be kept (:func:`_keeps_rows`); a test compares the MPC's plans of random problems and of their
canonical forms.
"""
from __future__ import annotations

import math

from .config import OcpConfig
from .types import PlanningProblem, SpeedLimit


def speed_cap(cfg: OcpConfig, x0, limit: float) -> float:
    """Upper bound [m/s] of the speed of any plan from x0 (4,) whose stages keep to ``limit`` [m/s]
    (see the module docstring)."""
    v_over = float(x0[1]) + (max(float(x0[2]), 0.0) + max(float(x0[3]), 0.0) * cfg.t_d) ** 2 / (2.0 * abs(cfg.j_min))
    return max(min(limit, cfg.v_max), v_over) + cfg.a_max * cfg.t_d


def _keeps_rows(cfg: OcpConfig, v0: float, a0: float, j0: float, limit: float) -> bool:
    """Whether the hard rows can be kept from the start (v0, a0, j0): no unavoidable overshoot of
    ``limit``, and the braking can be released before v = 0 (the overshoot terms of
    :func:`speed_cap`, with 0.1 m/s of margin). The reach rules apply only to such starts: from
    beyond a row, the least-violating plan trades the exact penalty against the other rows
    (measured: removing an unreachable lead moved such plans by up to 2.6 m)."""
    up = (max(a0, 0.0) + max(j0, 0.0) * cfg.t_d) ** 2 / (2.0 * abs(cfg.j_min))
    down = (max(-a0, 0.0) + max(-j0, 0.0) * cfg.t_d) ** 2 / (2.0 * cfg.j_max)
    return (v0 + up <= limit - 0.1 and v0 >= down + 0.1 and cfg.a_min <= a0 <= cfg.a_max
            and cfg.j_min <= j0 <= cfg.j_max)


def canonical_problem(problem: PlanningProblem, cfg: OcpConfig) -> PlanningProblem:
    """The canonical form of ``problem`` (the same object when nothing applies); see the module
    docstring. Scalar arithmetic and one reduction over the lead: it runs before every learned plan."""
    sl = problem.speed_limit
    x0 = problem.x0
    s0, v0, a0, j0 = x0.tolist()  # a validated float64 (4,) array: Python floats
    v1, v2, sc = min(sl.v_max_1, cfg.v_max), min(sl.v_max_2, cfg.v_max), sl.s_change
    if not math.isfinite(sc) or v1 == v2:
        v2, sc = v1, math.inf
    elif sc <= s0:
        v1, sc = v2, math.inf
    lead = problem.lead
    # the reach rules need a start that can keep the hard rows; most problems need neither rule
    feasible = (math.isfinite(sc) or lead is not None) and _keeps_rows(cfg, v0, a0, j0, v1)
    reach = cfg.horizon * cfg.t_d   # s_k <= s0 + cap t_k + 1 m, largest at the last stage
    if feasible and math.isfinite(sc) and sc > s0 + speed_cap(cfg, x0, v1) * reach + 1.0:
        v2, sc = v1, math.inf       # the change cannot be reached under v_max_1
    if lead is not None and feasible and not math.isfinite(sc):
        # the row is inactive when the nearest predicted lead position exceeds the farthest reachable
        # ego position by the largest safety distance the ego could need (at its largest speed, a lead
        # at standstill) plus a margin
        cap = speed_cap(cfg, x0, v1)
        need = max(cap * cap / (2.0 * cfg.a_brake) + cap * cfg.t_brake, cfg.d_min)
        if float(lead[:, 0].min()) - (s0 + cap * reach + 1.0) >= need + 1.0:
            lead = None
    if lead is problem.lead and (v1, v2, sc) == sl.as_tuple():
        return problem
    return PlanningProblem._derived(x0, lead, SpeedLimit(v1, v2, sc))
