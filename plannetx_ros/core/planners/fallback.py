"""The safe braking plan: the answer of every backend when its own solve fails.

Jerk-limited deceleration to ``a_fallback`` (default 3 m/s^2, within the box) and then an exact
stop: v, a and j reach 0 together and the ego stands still; v never goes below 0. Controls are
computed per stage and the states come from the exact dynamics (up to the ~1e-15 rounding residue
removed at the stop), so the plan is consistent.
"""
from __future__ import annotations

import functools
import math
import time
from typing import Optional

import numpy as np

from ..config import OcpConfig
from ..dynamics import discrete_matrices
from ..types import Plan, PlanningProblem, PlanStatus

_STOP_STEPS = (3, 4, 5, 6)   # lengths tried for the exact stop (3 = the fewest a triple integrator needs)
_NEAR_STOP = 3.0             # m/s: below this speed the exact stop is tried at every stage


@functools.lru_cache(maxsize=8)
def _scalar_model(t_d: float) -> tuple[tuple, tuple, dict]:
    """A_d and B_d of ``core.dynamics`` as nested tuples (the plan is built with scalar arithmetic: ~30
    small steps, where numpy's per-call cost dominates), and per exact-stop length m the maps
    (A3^m (3, 3), pinv of the m-step control map (m, 3)) of the [v, a, j] chain, as tuples."""
    a_d, b_d = discrete_matrices(t_d)
    a3, b3 = a_d[1:, 1:], b_d[1:]
    maps = {}
    for m in _STOP_STEPS:
        ctrl = np.stack([np.linalg.matrix_power(a3, m - 1 - i) @ b3 for i in range(m)], axis=1)  # (3, m)
        maps[m] = (tuple(map(tuple, np.linalg.matrix_power(a3, m))), tuple(map(tuple, np.linalg.pinv(ctrl))))
    return tuple(map(tuple, a_d)), tuple(b_d), maps


def _step(model: tuple, x: tuple, u: float) -> tuple:
    """x_{k+1} = A_d x_k + B_d u (scalars, written out: this is the inner loop)."""
    (r0, r1, r2, r3), (b0, b1, b2, b3) = model[0], model[1]
    s, v, a, j = x
    return (r0[0] * s + r0[1] * v + r0[2] * a + r0[3] * j + b0 * u,
            r1[0] * s + r1[1] * v + r1[2] * a + r1[3] * j + b1 * u,
            r2[0] * s + r2[1] * v + r2[2] * a + r2[3] * j + b2 * u,
            r3[0] * s + r3[1] * v + r3[2] * a + r3[3] * j + b3 * u)


def _exact_stop(cfg: OcpConfig, model: tuple, x: tuple, steps_left: int) -> Optional[list]:
    """Controls (m) that bring [v, a, j] from x to exactly 0 in the fewest m steps while v >= 0 and a,
    j stay in their boxes at every stage; None when no such m <= steps_left exists."""
    for m, (am, pinv) in model[2].items():
        if m > steps_left:
            break
        y3 = [am[i][0] * x[1] + am[i][1] * x[2] + am[i][2] * x[3] for i in range(3)]
        u = [-(row[0] * y3[0] + row[1] * y3[1] + row[2] * y3[2]) for row in pinv]
        y = x
        ok = True
        for ui in u:
            y = _step(model, y, ui)
            if (y[1] < -1e-9 or not cfg.a_min - 1e-9 <= y[2] <= cfg.a_max + 1e-9
                    or not cfg.j_min - 1e-9 <= y[3] <= cfg.j_max + 1e-9):
                ok = False
                break
        if ok:
            return u
    return None


def _rule_control(cfg: OcpConfig, x: tuple, a_target: float) -> float:
    """Snap [m/s^4] that moves a towards ``a_target`` at the largest jerk within the box."""
    h = cfg.t_d
    j_target = min(max((a_target - x[2]) / h, cfg.j_min), cfg.j_max)
    return (j_target - x[3]) / h


def _min_speed_after_release(cfg: OcpConfig, model: tuple, x: tuple) -> float:
    """Lowest speed [m/s] while a is ramped back to 0 within the jerk box from state x (simulated
    only when the speed is within twice the continuous-time loss a^2 / (2 j_max) plus 1 m/s of 0)."""
    loss = (max(-x[2], 0.0) + max(-x[3], 0.0) * cfg.t_d) ** 2 / (2.0 * cfg.j_max)
    if x[1] > 2.0 * loss + 1.0:
        return x[1] - 2.0 * loss - 1.0   # a lower bound, > 0: braking on is safe
    y = x
    v_min = y[1]
    for _ in range(int(math.ceil((cfg.a_max - cfg.a_min) / (cfg.j_max * cfg.t_d))) + 3):
        if y[2] >= 0.0 and y[3] >= 0.0:
            break
        y = _step(model, y, _rule_control(cfg, y, 0.0))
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
    model = _scalar_model(float(cfg.t_d))
    a_row, b_v = model[0][1], model[1][1]
    n = cfg.horizon
    a_fb = max(a_fallback, cfg.a_min)
    x = tuple(float(v) for v in np.asarray(x0, dtype=np.float64))
    states = [x]
    controls = [0.0] * n
    k = 0
    while k < n:
        if x[1] == 0.0 and x[2] == 0.0 and x[3] == 0.0:
            states.extend([x] * (n - k))      # standing still: snap 0 keeps it exactly
            break
        stop = _exact_stop(cfg, model, x, n - k) if x[1] <= _NEAR_STOP else None
        if stop is not None:
            for u in stop:
                x = _step(model, x, u)
                controls[k] = u
                k += 1
                states.append(x)
            x = (x[0], 0.0, 0.0, 0.0)         # remove the rounding residue (~1e-15) of the exact stop
            states[k] = x
            continue
        # Brake unless braking for one more stage leaves no jerk-limited release that keeps v >= 0.
        u = _rule_control(cfg, x, a_fb)
        if _min_speed_after_release(cfg, model, _step(model, x, u)) < 0.0:
            u = _rule_control(cfg, x, 0.0)
        nxt = _step(model, x, u)
        if nxt[1] < 0.0:   # would reverse: the snap that ends this stage at v = 0
            u = -(a_row[0] * x[0] + a_row[1] * x[1] + a_row[2] * x[2] + a_row[3] * x[3]) / b_v
            nxt = _step(model, x, u)
            nxt = (nxt[0], 0.0, nxt[2], nxt[3])
        x = nxt
        controls[k] = u
        k += 1
        states.append(x)
    return np.array(states, dtype=np.float64), np.array(controls, dtype=np.float64)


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
