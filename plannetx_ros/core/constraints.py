"""The OCP's rows and their violations: the one definition used by the planners and the simulator.

Rows (DESIGN.md section 3), stages k = 1..N of a plan (stage 0 is the measured state):

- ``v_min`` / ``v_max``, ``a_min`` / ``a_max``, ``j_min`` / ``j_max``: hard boxes;
- the speed limit ``v_k <= v_max(s_k)`` (``v_max_1`` before ``s_change``, ``v_max_2`` after): hard;
- the safety distance ``max((v_k^2 - vl_k^2) / (2 a_brake) + v_k t_brake, d_min) <= sl_k - s_k``: soft
  (its slack zeta_k is penalised), so a plan may break it where a crash is unavoidable.

:func:`check_plan` measures every row of a plan in O(N) numpy; :class:`PlanCheck` says which rows a
plan breaks and by how much. A planner's status uses it to decide ``success``: a plan is not a
success when it breaks a box by more than ``HARD_TOL``, the speed limit by more than
``SPEED_LIMIT_TOL`` or the safety distance by more than ``SLACK_TOL`` (the MPC reports a slack only
where it is unavoidable, and then says so too). The simulator counts violations with the same
tolerances.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Optional

import numpy as np

from .config import OcpConfig
from .types import PlanningProblem, SpeedLimit

# Tolerances of a plan's check, the same as the closed-loop simulator's (``core/sim``): a plan is a
# success only if driving it would not be counted as a violation there. The MPC meets its hard rows
# to ~1e-8 and reports a slack above 1e-3 m only where it is unavoidable, so no tolerance here is one
# the MPC needs.
HARD_TOL = 1e-3          # SI units of the row (m/s, m/s^2, m/s^3): the v, a and j boxes (v >= 0 included)
SPEED_LIMIT_TOL = 0.05   # m/s: the speed limit
SLACK_TOL = 0.1          # m: the safety distance
_S_TOL = 1e-7      # m: position tolerance at the speed-limit change (s == s_change may take either limit)

ROWS = ("v_min", "v_max", "a_min", "a_max", "j_min", "j_max", "speed_limit", "safety_distance")


def safety_distance(cfg: OcpConfig, v, v_lead):
    """The paper's safety distance max((v^2 - v_l^2) / (2 a_brake) + v t_brake, d_min) [m]; scalars or arrays."""
    d = (np.square(v) - np.square(v_lead)) / (2.0 * cfg.a_brake) + np.multiply(v, cfg.t_brake)
    out = np.maximum(d, cfg.d_min)
    return float(out) if np.ndim(out) == 0 else out


def speed_limit_upper(limit: SpeedLimit, s: np.ndarray) -> np.ndarray:
    """The speed-limit row's bound at positions s (either limit within ``_S_TOL`` of the change)."""
    s = np.asarray(s, dtype=np.float64)
    if not limit.has_change:
        return np.full(s.shape, limit.v_max_1)
    both = max(limit.v_max_1, limit.v_max_2)
    return np.where(s < limit.s_change - _S_TOL, limit.v_max_1,
                    np.where(s > limit.s_change + _S_TOL, limit.v_max_2, both))


@dataclasses.dataclass(frozen=True)
class PlanCheck:
    """Violations of a plan's rows over stages 1..N: ``violation[row]`` >= 0 (SI units of the row; 0 =
    satisfied) for every name in ``ROWS``, and ``finite`` (all states finite)."""

    finite: bool
    violation: dict

    @property
    def max_slack(self) -> float:
        """Largest safety-distance slack [m]."""
        return self.violation["safety_distance"]

    @property
    def max_hard(self) -> float:
        """Largest violation of a hard row (boxes, speed limit) [SI units]."""
        return max(v for r, v in self.violation.items() if r != "safety_distance")

    def broken(self, hard_tol: float = HARD_TOL, slack_tol: float = SLACK_TOL,
               limit_tol: float = SPEED_LIMIT_TOL) -> list[tuple[str, float]]:
        """(row, violation) of every row broken beyond its tolerance, largest first."""
        tol = {"safety_distance": slack_tol, "speed_limit": limit_tol}
        out = [(r, v) for r, v in self.violation.items() if v > tol.get(r, hard_tol)]
        return sorted(out, key=lambda rv: -rv[1])

    def ok(self, hard_tol: float = HARD_TOL, slack_tol: float = SLACK_TOL, limit_tol: float = SPEED_LIMIT_TOL) -> bool:
        """True when the plan is finite and breaks no row beyond its tolerance."""
        return self.finite and not self.broken(hard_tol, slack_tol, limit_tol)

    def message(self, hard_tol: float = HARD_TOL, slack_tol: float = SLACK_TOL,
                limit_tol: float = SPEED_LIMIT_TOL) -> str:
        """One line naming the broken rows and by how much ('' when none)."""
        if not self.finite:
            return "plan is not finite"
        parts = []
        for row, v in self.broken(hard_tol, slack_tol, limit_tol):
            unit = {"v": "m/s", "a": "m/s^2", "j": "m/s^3"}.get(row[0], "m/s")
            if row == "safety_distance":
                parts.append(f"safety distance broken by up to {v:.3f} m")
            elif row == "speed_limit":
                parts.append(f"speed limit exceeded by up to {v:.3f} m/s")
            elif row == "v_min":
                parts.append(f"speed below {row} (negative speed) by up to {v:.3f} m/s")
            else:
                parts.append(f"{row} bound broken by up to {v:.3g} {unit}")
        return "; ".join(parts)


def check_plan(cfg: OcpConfig, states: np.ndarray, problem: PlanningProblem,
               lead: Optional[np.ndarray] = None) -> PlanCheck:
    """Measure every row of ``states`` (N+1, 4) against ``problem`` (its lead prediction (N+1, 3) and
    speed limit); ``lead`` overrides the problem's lead rows (N+1, >=2) [s, v]."""
    X = np.asarray(states, dtype=np.float64)
    Y = X[1:]
    # the box rows from the stage-wise minima and maxima: max_k(c - x_k) = c - min_k x_k exactly
    # (rounding is monotone), two reductions instead of six, and as min and max propagate NaN and
    # inf, the states are finite iff these extremes and x0 are (this runs after every learned plan)
    lo, hi = Y.min(axis=0).tolist(), Y.max(axis=0).tolist()
    if not all(map(math.isfinite, lo + hi + X[0].tolist())):
        return PlanCheck(False, {r: float("inf") for r in ROWS})
    _, v_lo, a_lo, j_lo = lo
    _, v_hi, a_hi, j_hi = hi
    sl = problem.speed_limit
    limit = v_hi - sl.v_max_1 if not sl.has_change else \
        float((Y[:, 1] - speed_limit_upper(sl, Y[:, 0])).max())
    viol = {
        "v_min": max(0.0, cfg.v_min - v_lo), "v_max": max(0.0, v_hi - cfg.v_max),
        "a_min": max(0.0, cfg.a_min - a_lo), "a_max": max(0.0, a_hi - cfg.a_max),
        "j_min": max(0.0, cfg.j_min - j_lo), "j_max": max(0.0, j_hi - cfg.j_max),
        "speed_limit": max(0.0, limit), "safety_distance": 0.0,
    }
    lead_rows = problem.lead if lead is None else lead
    if lead_rows is not None:
        L = np.asarray(lead_rows, dtype=np.float64)[1:]
        need = safety_distance(cfg, Y[:, 1], L[:, 1])
        viol["safety_distance"] = max(0.0, float((need - (L[:, 0] - Y[:, 0])).max()))
    return PlanCheck(True, viol)


def box_excess(cfg: OcpConfig, X: np.ndarray) -> np.ndarray:
    """Largest violation of the v, a and j box rows (v >= 0 included) over stages 1..N of each
    trajectory in X (M, N+1, 4) [SI units of the row]; (M,), 0 where every box holds. The batched
    form of ``check_plan``'s box rows (a test pins it), for screening expert data."""
    Y = np.asarray(X, dtype=np.float64)[:, 1:]
    v, a, j = Y[..., 1], Y[..., 2], Y[..., 3]
    per = np.stack([cfg.v_min - v, v - cfg.v_max, cfg.a_min - a, a - cfg.a_max, cfg.j_min - j, j - cfg.j_max])
    return np.maximum(per.max(axis=(0, 2)), 0.0)


def row_excess_torch(cfg: OcpConfig, X, P):
    """The rows' signed excess over stages 1..N in torch, for training (a test pins it to
    :func:`check_plan`): X (B, N+1, 4) states, P (B, N+1, 6) parameters [s_lead, v_lead, a_lead,
    v_max_1, v_max_2, s_change]. Returns (distance [m], speed limit [m/s], v_min [m/s]), each (B, N):
    positive where the row is broken (``check_plan``'s violation is the positive part's maximum;
    the speed limit's bound is taken strictly at the change, without ``_S_TOL``)."""
    import torch

    s, v = X[:, 1:, 0], X[:, 1:, 1]
    sl, vl = P[:, 1:, 0], P[:, 1:, 1]
    need = torch.clamp((v * v - vl * vl) / (2.0 * cfg.a_brake) + v * cfg.t_brake, min=cfg.d_min)
    dist = need - (sl - s)
    vmax = torch.where(s < P[:, 1:, 5], P[:, 1:, 3], P[:, 1:, 4]).clamp(max=cfg.v_max)
    return dist, v - vmax, cfg.v_min - v
