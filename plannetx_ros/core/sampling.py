"""Random planning problems from the paper's training distribution (used by benchmarks and datasets).

Initial ego state uniform in the box constraints (s = 0; the current speed limit is part of the
speed box, see ``overspeed``); a lead ahead (gap uniform in
[d_min, 150] m, speed uniform in [v_min, v_max], acceleration uniform in [a_min, a_max]) predicted
with the paper's forward prediction; with probability ``p_change`` a speed-limit change (second
limit and its position ``s_change`` uniform in [5, 150] m), otherwise one limit; both limits
uniform in [10, v_max]. With probability ``p_cutin`` a cut-in: from a random stage on, the
prediction is that of a different, closer car (gap uniform between d_min and the original
lead's gap at that stage). Instances where a crash is unavoidable are filtered out by the caller
(``is_crash_free``), as the paper does, because only a solve can tell.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from .config import OcpConfig
from .prediction import predict_lead
from .types import PlanningProblem


@dataclasses.dataclass(frozen=True)
class SampleInfo:
    """What was drawn: whether the instance has a speed-limit change and/or a cut-in, and at which stage."""

    has_change: bool
    has_cutin: bool
    cutin_stage: int


def sample_problem(rng: np.random.Generator, cfg: OcpConfig, p_change: float = 1 / 3,
                   p_cutin: float = 1 / 3, overspeed: bool = False,
                   widened: bool = False) -> tuple[PlanningProblem, SampleInfo]:
    """One random problem and what was drawn. Deterministic for a given generator state.

    The speed limit in force at s = 0 is part of the instance's box, so by default the initial
    speed is uniform in [v_min, min(v_max, v_max_1)]. ``overspeed=True`` draws it in
    [v_min, v_max] regardless of the limit (instances that start up to 26 m/s too fast; the plan is
    then the least-violating one). ``widened=True`` adds what real traffic produces and the paper's
    ranges leave out (draws appended after the paper's, so the paper's part of an instance is the
    same as without): see :func:`_widen`.
    """
    n, c = cfg.horizon, cfg
    v1 = rng.uniform(10.0, c.v_max)
    v_top = c.v_max if overspeed else min(c.v_max, v1)
    x0 = np.array([0.0, rng.uniform(c.v_min, v_top), rng.uniform(c.a_min, c.a_max),
                   rng.uniform(c.j_min, c.j_max)])
    gap = rng.uniform(c.d_min, 150.0)
    lead = predict_lead(gap, rng.uniform(c.v_min, c.v_max), rng.uniform(c.a_min, c.a_max), n, c.t_d, c.t_acc)
    has_cutin = rng.uniform() < p_cutin
    k_c = -1
    if has_cutin:
        k_c = int(rng.integers(0, n + 1))
        gap_k = lead[k_c, 0] - 0.0
        s_new = rng.uniform(min(c.d_min, gap_k), gap_k)
        other = predict_lead(s_new, rng.uniform(c.v_min, c.v_max), rng.uniform(c.a_min, c.a_max),
                             n - k_c, c.t_d, c.t_acc)
        lead[k_c:] = other
    has_change = rng.uniform() < p_change
    if has_change:
        limit = (v1, rng.uniform(10.0, c.v_max), rng.uniform(5.0, 150.0))
    else:
        limit = (v1, v1, float("inf"))
    if widened:
        x0, lead, limit = _widen(rng, cfg, x0, lead, limit, overspeed)
    return PlanningProblem(x0=x0, lead=lead, speed_limit=limit), SampleInfo(has_change, has_cutin, k_c)


WIDE_V_LOW = 3.0   # m/s: lowest speed limit of the widened distribution (city and work-zone limits)


def _widen(rng: np.random.Generator, cfg: OcpConfig, x0: np.ndarray, lead: np.ndarray, limit: tuple,
           overspeed: bool) -> tuple[np.ndarray, np.ndarray, tuple]:
    """The widened part of an instance, each with its own probability:

    - 0.25: the limits redrawn in [WIDE_V_LOW, v_max] (below the paper's 10 m/s), the speed kept in its box;
    - 0.15: the lead stands still (v = a = 0), 0.15: it follows at 0.6-1.6 times the safety distance
      at about the ego's speed (the state a following car is in most of the time);
    - 0.2: a cut-out: from a random stage the prediction is that of a car 5-120 m farther ahead;
    - 0.15: a second cut-in after a random stage (a closer car).
    """
    n, c = cfg.horizon, cfg
    x0 = x0.copy()
    lead = lead.copy()
    v1, v2, sc = limit
    if rng.uniform() < 0.25:
        v1 = rng.uniform(WIDE_V_LOW, c.v_max)
        v2 = rng.uniform(WIDE_V_LOW, c.v_max) if np.isfinite(sc) else v1
        if not overspeed:
            x0[1] = min(x0[1], v1)
    u = rng.uniform()
    if u < 0.15:
        lead[:] = predict_lead(lead[0, 0], 0.0, 0.0, n, c.t_d, c.t_acc)
    elif u < 0.30:
        vl = max(0.0, x0[1] + rng.uniform(-3.0, 3.0))
        need = max((x0[1] ** 2 - vl ** 2) / (2 * c.a_brake) + x0[1] * c.t_brake, c.d_min)
        lead[:] = predict_lead(need * rng.uniform(0.6, 1.6), vl, rng.uniform(-2.0, 1.5), n, c.t_d, c.t_acc)
    if rng.uniform() < 0.2:
        k_o = int(rng.integers(1, n + 1))
        far = lead[k_o, 0] + rng.uniform(5.0, 120.0)
        lead[k_o:] = predict_lead(far, rng.uniform(c.v_min, c.v_max), rng.uniform(-2.0, 2.0), n - k_o, c.t_d, c.t_acc)
    if rng.uniform() < 0.15:
        k_c = int(rng.integers(1, n + 1))
        gap_k = lead[k_c, 0]
        s_new = rng.uniform(min(c.d_min, gap_k), gap_k)
        lead[k_c:] = predict_lead(s_new, rng.uniform(c.v_min, c.v_max), rng.uniform(c.a_min, c.a_max),
                                  n - k_c, c.t_d, c.t_acc)
    return x0, lead, (v1, v2, sc)


def is_crash_free(max_distance_slack: float, tol: float = 1e-3) -> bool:
    """The paper's filter: keep an instance when the optimal plan keeps the safety distance (slack <= tol m)."""
    return max_distance_slack <= tol


def next_step_problem(problem: PlanningProblem, plan_states: np.ndarray, t_d: float) -> PlanningProblem:
    """The following MPC step: ego moved to the plan's stage 1, lead prediction shifted by one stage.

    The lead's last point is extrapolated at its last speed and acceleration (non-negative speed),
    the speed limit stays where it is (absolute s). Used for warm-start benchmarks and tests.
    """
    x1 = np.array(plan_states[1], dtype=np.float64)
    x1[1] = max(x1[1], 0.0)
    lead = None
    if problem.lead is not None:
        lead = np.empty_like(problem.lead)
        lead[:-1] = problem.lead[1:]
        s, v, a = problem.lead[-1]
        v_next = max(v + a * t_d, 0.0)
        lead[-1] = [s + 0.5 * (v + v_next) * t_d, v_next, a if v_next > 0 else 0.0]
    return PlanningProblem(x0=x1, lead=lead, speed_limit=problem.speed_limit)
