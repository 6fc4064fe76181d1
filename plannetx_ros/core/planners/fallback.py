"""The safe braking plan: the answer of every backend when its own solve fails.

Jerk-limited deceleration to ``a_fallback`` (default 3 m/s^2, within the box) and then an exact
stop: v, a and j reach 0 together and the ego stands still; v never goes below 0. Controls are
computed per stage and the states come from the exact dynamics (up to the ~1e-15 rounding residue
removed at the stop), so the plan is consistent.
"""
from __future__ import annotations

import functools
import time
from typing import Optional

import numpy as np

from ..config import OcpConfig
from ..dynamics import discrete_matrices
from ..types import Plan, PlanningProblem, PlanStatus

_STOP_STEPS = (3, 4, 5, 6)   # lengths tried for the exact stop (3 = the fewest a triple integrator needs)
_NEAR_STOP = 3.0             # m/s: below this speed the exact stop is tried at every stage


@functools.lru_cache(maxsize=8)
def _stop_maps(t_d: float) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Per length m: (A3^m (3, 3), pinv of the m-step control map (m, 3)) of the [v, a, j] chain."""
    a_d, b_d = discrete_matrices(t_d)
    a3, b3 = a_d[1:, 1:], b_d[1:]
    maps = {}
    for m in _STOP_STEPS:
        ctrl = np.stack([np.linalg.matrix_power(a3, m - 1 - i) @ b3 for i in range(m)], axis=1)  # (3, m)
        maps[m] = (np.linalg.matrix_power(a3, m), np.linalg.pinv(ctrl))
    return maps


def _exact_stop(cfg: OcpConfig, x: np.ndarray, steps_left: int) -> Optional[np.ndarray]:
    """Controls (m,) that bring [v, a, j] from x to exactly 0 in the fewest m steps while v >= 0 and a,
    j stay in their boxes at every stage; None when no such m <= steps_left exists."""
    a_d, b_d = discrete_matrices(cfg.t_d)
    for m, (am, pinv) in _stop_maps(cfg.t_d).items():
        if m > steps_left:
            break
        u = -pinv @ (am @ x[1:])
        y = np.array(x, dtype=np.float64)
        ok = True
        for ui in u:
            y = a_d @ y + b_d * ui
            if (y[1] < -1e-9 or not cfg.a_min - 1e-9 <= y[2] <= cfg.a_max + 1e-9
                    or not cfg.j_min - 1e-9 <= y[3] <= cfg.j_max + 1e-9):
                ok = False
                break
        if ok:
            return u
    return None


def _rule_control(cfg: OcpConfig, x: np.ndarray, a_target: float) -> float:
    """Snap [m/s^4] that moves a towards ``a_target`` at the largest jerk within the box."""
    h = cfg.t_d
    j_target = min(max((a_target - x[2]) / h, cfg.j_min), cfg.j_max)
    return (j_target - x[3]) / h


def _min_speed_after_release(cfg: OcpConfig, x: np.ndarray) -> float:
    """Lowest speed [m/s] while a is ramped back to 0 within the jerk box from state x."""
    a_d, b_d = discrete_matrices(cfg.t_d)
    y = np.array(x, dtype=np.float64)
    v_min = y[1]
    for _ in range(int(np.ceil((cfg.a_max - cfg.a_min) / (cfg.j_max * cfg.t_d))) + 3):
        if y[2] >= 0.0 and y[3] >= 0.0:
            break
        y = a_d @ y + b_d * _rule_control(cfg, y, 0.0)
        v_min = min(v_min, y[1])
    return v_min


def braking_plan(cfg: OcpConfig, x0: np.ndarray, a_fallback: float = -3.0) -> tuple[np.ndarray, np.ndarray]:
    """States (N+1, 4) and controls (N,) of a jerk-limited stop from x0 that never reverses.

    Deceleration ramps to ``a_fallback`` within the jerk box; near standstill, as soon as an exact stop
    (v, a, j all 0 after 3-6 stages, v >= 0 and a, j in their boxes on the way) exists, it is taken and
    the ego then stands still (snap 0). A stage that would still reach v < 0 (a start already braking
    hard at low speed) gets the snap that puts it at v = 0 exactly, even beyond the jerk box: the ego
    must never reverse.
    """
    a_d, b_d = discrete_matrices(cfg.t_d)
    n = cfg.horizon
    a_fb = max(a_fallback, cfg.a_min)
    x = np.array(x0, dtype=np.float64)
    states = np.empty((n + 1, 4))
    controls = np.zeros(n)
    states[0] = x
    k = 0
    while k < n:
        v, a, j = x[1], x[2], x[3]
        if v == 0.0 and a == 0.0 and j == 0.0:
            states[k + 1:] = x      # standing still: snap 0 keeps it exactly
            break
        stop = _exact_stop(cfg, x, n - k) if v <= _NEAR_STOP else None
        if stop is not None:
            for u in stop:
                x = a_d @ x + b_d * u
                controls[k] = u
                k += 1
                states[k] = x
            x[1:] = 0.0             # remove the rounding residue (~1e-15) of the exact stop
            states[k] = x
            continue
        # Brake unless braking for one more stage leaves no jerk-limited release that keeps v >= 0.
        u = _rule_control(cfg, x, a_fb)
        if _min_speed_after_release(cfg, a_d @ x + b_d * u) < 0.0:
            u = _rule_control(cfg, x, 0.0)
        nxt = a_d @ x + b_d * u
        if nxt[1] < 0.0:   # would reverse: the snap that ends this stage at v = 0
            u = -(a_d[1] @ x) / b_d[1]
            nxt = a_d @ x + b_d * u
            nxt[1] = 0.0
        x = nxt
        controls[k] = u
        k += 1
        states[k] = x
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
