"""The safe braking plan: the answer of every backend when its own solve fails.

Jerk-limited deceleration to ``a_fallback`` (default 3 m/s^2, within the box) and then a smooth
stop: the acceleration target is released in time so that v reaches 0 with a = 0. Controls are
computed per stage and the states come from the exact dynamics, so the plan is consistent.
"""
from __future__ import annotations

import time

import numpy as np

from ..config import OcpConfig
from ..dynamics import discrete_matrices
from ..types import Plan, PlanningProblem, PlanStatus


def braking_plan(cfg: OcpConfig, x0: np.ndarray, a_fallback: float = -3.0) -> tuple[np.ndarray, np.ndarray]:
    """States (N+1, 4) and controls (N,) of a jerk-limited stop from x0."""
    a_d, b_d = discrete_matrices(cfg.t_d)
    n, h = cfg.horizon, cfg.t_d
    a_fb = max(a_fallback, cfg.a_min)
    x = np.array(x0, dtype=np.float64)
    states = np.empty((n + 1, 4))
    controls = np.empty(n)
    states[0] = x
    jerk_up = max(cfg.j_max, 1e-6)
    for k in range(n):
        v, a, j = x[1], x[2], x[3]
        # Speed lost while ramping a back to 0 at j_max: a^2 / (2 j_max). Release before standstill.
        stop_margin = a * a / (2.0 * jerk_up) if a < 0 else 0.0
        a_target = 0.0 if v <= stop_margin + 1e-9 else a_fb
        j_target = np.clip((a_target - a) / h, cfg.j_min, cfg.j_max)
        u = (j_target - j) / h
        x = a_d @ x + b_d * u
        controls[k] = u
        states[k + 1] = x
    return states, controls


class BrakePlanner:
    """Planner backend that always returns the braking plan (useful as an explicit safe mode)."""

    def __init__(self, cfg: OcpConfig) -> None:
        self.name = "brake"
        self.config = cfg

    def plan(self, problem: PlanningProblem) -> Plan:
        t0 = time.perf_counter()
        problem.check_horizon(self.config.horizon)
        states, controls = braking_plan(self.config, problem.x0)
        status = PlanStatus(planner=self.name, success=True, solver_status="braking",
                            solve_time_s=time.perf_counter() - t0, message="braking plan")
        return Plan(states, controls, status)

    def reset(self) -> None:
        pass


def make_brake(cfg: OcpConfig, **kwargs) -> BrakePlanner:
    if kwargs:
        raise ValueError(f"brake planner takes no options, got {sorted(kwargs)}")
    return BrakePlanner(cfg)
