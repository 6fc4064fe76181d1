"""The closed-loop metrics (DESIGN.md section 7): the one definition used by ``benchmark``, ``compare``
and the demo.

A closed-loop run is given as a :class:`RunTrace` (plain arrays, one row per step k = 0..K at
t_k = k t_d; a simulator run via :meth:`RunTrace.from_sim`, a bag by building the arrays directly).

**Distance to the reference** (the paper's Avg ||Δs||, ||Δv||, ||Δa||): for one scenario,
``d_s = sqrt(mean_k (s_k^B - s_k^A)^2)`` over the steps k = 0..min(K_A, K_B) both runs have (likewise
d_v, d_a; :func:`trajectory_distance`); the table's Avg ||Δs|| is the mean of d_s over scenarios
(:func:`aggregate`).

**Per-run metrics** (:func:`run_metrics`, keys in ``RUN_KEYS``), over the driven states k = 1..K
(the states the planner caused; k = 0 is the scenario's start) unless noted:

- ``collision_front`` / ``collision_cut_in`` / ``collision_from_behind``: number of distinct cars the
  ego collided with, by class (the simulator classifies, see ``core/sim/closed_loop.py``);
- ``min_gap_m``: smallest bumper gap to the lead over k = 0..K (None: never a lead);
- ``min_time_headway_s``: smallest gap / v over steps with a lead and v > ``V_HEADWAY_MIN``;
- ``steps_inside_safety_distance`` / ``time_inside_safety_distance_s``: steps (and their time,
  steps x t_d) with gap < safety distance - ``tol_distance``; ``max_safety_deficit_m`` the largest
  shortfall (safety distance from ``core/constraints.py``);
- ``v_min``/``v_max``, ``a_min``/``a_max``, ``j_min``/``j_max``: the driven box; ``box_violation_steps``:
  steps where v, a or j is outside the OcpConfig box by more than ``tol_box``;
- ``v_negative``: steps where the planner's control would have driven the ego below v = 0 (the
  simulator stopped it at v = 0); ``speed_limit_violation_steps`` (v > limit + ``tol_speed``) and
  ``max_speed_excess_mps``;
- ``non_success`` / ``fallbacks`` / ``planner_errors``: plans with ``status.success`` False, with
  ``status.fallback_used``, and steps where the planner raised or returned a non-finite control;
- ``plan_time_{mean,median,p95,max}_ms``: the closed-loop ``status.solve_time_s`` of the run's plans
  (wall time inside the loop; the paper's policy/planning time is measured separately, min over
  repetitions, see ``benchmark --timing-reps``).

**Aggregation** (:func:`aggregate`): per planner, over all scenarios and per scenario kind; each key's
rule is in ``AGGREGATION`` (mean, sum, min, max; collisions also as the number of scenarios with one).
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any, Iterable, Mapping, Optional, Sequence

import numpy as np

from ..config import OcpConfig
from ..constraints import HARD_TOL, SLACK_TOL, SPEED_LIMIT_TOL, safety_distance

COLLISION_CLASSES: tuple[str, ...] = ("front", "cut_in", "from_behind")
V_HEADWAY_MIN = 0.5  # m/s: time headway gap / v is defined only above this speed

RUN_KEYS: tuple[str, ...] = (
    "steps", "duration_s",
    "collision_front", "collision_cut_in", "collision_from_behind", "collisions",
    "min_gap_m", "min_time_headway_s",
    "steps_inside_safety_distance", "time_inside_safety_distance_s", "max_safety_deficit_m",
    "v_min", "v_max", "a_min", "a_max", "j_min", "j_max", "box_violation_steps",
    "v_negative", "speed_limit_violation_steps", "max_speed_excess_mps",
    "non_success", "fallbacks", "planner_errors",
    "plan_time_mean_ms", "plan_time_median_ms", "plan_time_p95_ms", "plan_time_max_ms",
)

# How each per-run key (and the distances d_s, d_v, d_a) combines over scenarios.
AGGREGATION: dict[str, str] = {
    "d_s": "mean", "d_v": "mean", "d_a": "mean",
    "steps": "sum", "duration_s": "sum",
    "collision_front": "sum", "collision_cut_in": "sum", "collision_from_behind": "sum", "collisions": "sum",
    "min_gap_m": "min", "min_time_headway_s": "min",
    "steps_inside_safety_distance": "sum", "time_inside_safety_distance_s": "sum", "max_safety_deficit_m": "max",
    "v_min": "min", "v_max": "max", "a_min": "min", "a_max": "max", "j_min": "min", "j_max": "max",
    "box_violation_steps": "sum", "v_negative": "sum", "speed_limit_violation_steps": "sum",
    "max_speed_excess_mps": "max", "non_success": "sum", "fallbacks": "sum", "planner_errors": "sum",
    "plan_time_mean_ms": "mean", "plan_time_median_ms": "mean", "plan_time_p95_ms": "mean", "plan_time_max_ms": "max",
}


@dataclasses.dataclass(frozen=True, eq=False)
class RunTrace:
    """One closed-loop run as arrays; K steps, rows k = 0..K at t_k = k t_d.

    ``t`` (K+1,) [s]; ``ego`` (K+1, 4) driven [s, v, a, j] (s = front bumper) [SI];
    ``lead`` (K+1, 3) the current lead's rear [s, v, a] at each step, NaN rows where there is no lead;
    ``speed_limit`` (K+1,) [m/s] the limit in force at the ego's position;
    ``success`` / ``fallback`` (K,) bool and ``solve_time_s`` (K,) [s] of the plan applied at step k;
    ``collisions``: class (``COLLISION_CLASSES``) -> number of distinct cars collided with (None: only
    ``front`` is derived, as the number of steps where a gap <= 0 starts);
    ``v_negative`` / ``planner_errors``: counts of those simulator events.
    """

    t: np.ndarray
    ego: np.ndarray
    lead: np.ndarray
    speed_limit: np.ndarray
    success: np.ndarray
    fallback: np.ndarray
    solve_time_s: np.ndarray
    collisions: Optional[Mapping[str, int]] = None
    v_negative: int = 0
    planner_errors: int = 0

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=np.float64).reshape(-1)
        n = t.shape[0]
        if n < 1:
            raise ValueError("RunTrace needs at least the initial state (K + 1 >= 1 rows)")
        ego = np.asarray(self.ego, dtype=np.float64)
        if ego.shape != (n, 4):
            raise ValueError(f"RunTrace.ego must be ({n}, 4), got {ego.shape}")
        lead = np.asarray(self.lead, dtype=np.float64)
        if lead.shape != (n, 3):
            raise ValueError(f"RunTrace.lead must be ({n}, 3), got {lead.shape}")
        lim = np.broadcast_to(np.asarray(self.speed_limit, dtype=np.float64), (n,)).copy()
        k = max(n - 1, 0)
        arrays = {"t": t, "ego": ego, "lead": lead, "speed_limit": lim}
        for name, dtype in (("success", bool), ("fallback", bool), ("solve_time_s", np.float64)):
            arr = np.asarray(getattr(self, name), dtype=dtype).reshape(-1)
            if arr.shape[0] != k:
                raise ValueError(f"RunTrace.{name} must have K = {k} entries (one per step), got {arr.shape[0]}")
            arrays[name] = arr
        if self.collisions is not None:
            bad = set(self.collisions) - set(COLLISION_CLASSES)
            if bad:
                raise ValueError(f"RunTrace.collisions: unknown classes {sorted(bad)}; valid: {COLLISION_CLASSES}")
        for name, arr in arrays.items():
            object.__setattr__(self, name, arr)

    @property
    def gap(self) -> np.ndarray:
        """(K+1,) bumper gap lead rear - ego front [m]; inf where there is no lead."""
        g = self.lead[:, 0] - self.ego[:, 0]
        return np.where(np.isfinite(g), g, np.inf)

    @classmethod
    def from_sim(cls, result: Any) -> "RunTrace":
        """From a ``core.sim.closed_loop.SimResult`` (statuses recorded by ``run_closed_loop``)."""
        statuses = result.statuses
        k = result.controls.shape[0]
        if len(statuses) != k:
            raise ValueError(f"RunTrace.from_sim: {len(statuses)} statuses for {k} steps (run it with run_closed_loop)")
        return cls(t=result.t, ego=result.ego, lead=result.lead_states, speed_limit=result.speed_limits,
                   success=np.asarray([bool(s.success) for s in statuses], dtype=bool),
                   fallback=np.asarray([bool(s.fallback_used) for s in statuses], dtype=bool),
                   solve_time_s=np.asarray([float(s.solve_time_s) for s in statuses], dtype=np.float64),
                   collisions=result.collisions_by_class(), v_negative=result.count("v_negative"),
                   planner_errors=result.count("planner_error"))


def trajectory_distance(ref: np.ndarray, other: np.ndarray) -> tuple[float, float, float]:
    """(d_s [m], d_v [m/s], d_a [m/s^2]): RMS differences of the driven s, v, a over the common steps.

    ``ref``, ``other``: (K_A + 1, >= 3) and (K_B + 1, >= 3) arrays with columns [s, v, a, ...] at the
    same times t_k = k t_d from the same start; rows k = 0..min(K_A, K_B) are compared.
    """
    a = np.asarray(ref, dtype=np.float64)
    b = np.asarray(other, dtype=np.float64)
    if a.ndim != 2 or b.ndim != 2 or a.shape[1] < 3 or b.shape[1] < 3:
        raise ValueError(f"trajectory_distance: need (K+1, >=3) arrays [s, v, a, ...], got {a.shape} and {b.shape}")
    n = min(a.shape[0], b.shape[0])
    if n == 0:
        raise ValueError("trajectory_distance: the runs have no common step")
    d = b[:n, :3] - a[:n, :3]
    if not np.all(np.isfinite(d)):
        raise ValueError("trajectory_distance: trajectories contain NaN or Inf")
    rms = np.sqrt(np.mean(d * d, axis=0))
    return float(rms[0]), float(rms[1]), float(rms[2])


def timing_stats(times_s: Iterable[float]) -> dict[str, Optional[float]]:
    """{'mean_ms', 'median_ms', 'p95_ms', 'max_ms'} of times in seconds (None when empty)."""
    t = np.asarray(list(times_s), dtype=np.float64) * 1e3
    if t.size == 0:
        return {"mean_ms": None, "median_ms": None, "p95_ms": None, "max_ms": None}
    return {"mean_ms": float(t.mean()), "median_ms": float(np.median(t)), "p95_ms": float(np.quantile(t, 0.95)),
            "max_ms": float(t.max())}


def _front_collisions_from_gap(gap: np.ndarray) -> int:
    hit = gap <= 0.0
    return int(np.sum(hit[1:] & ~hit[:-1])) + int(hit[0]) if hit.size else 0


def run_metrics(trace: RunTrace, cfg: Optional[OcpConfig] = None, tol_speed: float = SPEED_LIMIT_TOL,
                tol_box: float = HARD_TOL, tol_distance: float = SLACK_TOL) -> dict[str, Any]:
    """The per-run metrics (keys ``RUN_KEYS``; see the module docstring) of one run. JSON-ready: plain
    floats/ints, None where undefined (no lead, no plan). Tolerances as in the simulator."""
    cfg = cfg or OcpConfig()
    x, gap = trace.ego, trace.gap
    lead_v = trace.lead[:, 1]
    k = x.shape[0] - 1
    drv = slice(1, None)  # driven states k = 1..K
    has_lead = np.isfinite(gap)
    out: dict[str, Any] = {"steps": int(k), "duration_s": float(k * cfg.t_d)}
    if trace.collisions is None:
        coll = {"front": _front_collisions_from_gap(gap), "cut_in": 0, "from_behind": 0}
    else:
        coll = {c: int(trace.collisions.get(c, 0)) for c in COLLISION_CLASSES}
    for c in COLLISION_CLASSES:
        out[f"collision_{c}"] = coll[c]
    out["collisions"] = int(sum(coll.values()))
    out["min_gap_m"] = float(gap[has_lead].min()) if has_lead.any() else None
    hw = has_lead & (x[:, 1] > V_HEADWAY_MIN)
    out["min_time_headway_s"] = float(np.min(gap[hw] / x[hw, 1])) if hw.any() else None
    need = np.full(gap.shape, -np.inf)
    if has_lead.any():
        need[has_lead] = safety_distance(cfg, x[has_lead, 1], lead_v[has_lead])
    deficit = np.where(has_lead, need - gap, -np.inf)[drv]
    inside = deficit > tol_distance
    out["steps_inside_safety_distance"] = int(inside.sum())
    out["time_inside_safety_distance_s"] = float(inside.sum() * cfg.t_d)
    out["max_safety_deficit_m"] = float(max(0.0, deficit.max())) if deficit.size and np.isfinite(deficit.max()) else 0.0
    X = x[drv] if k else x
    for idx, name in ((1, "v"), (2, "a"), (3, "j")):
        out[f"{name}_min"] = float(X[:, idx].min())
        out[f"{name}_max"] = float(X[:, idx].max())
    box = np.zeros(X.shape[0], dtype=bool) if k else np.zeros(0, dtype=bool)
    if k:
        for idx, (lo, hi) in ((1, (cfg.v_min, cfg.v_max)), (2, (cfg.a_min, cfg.a_max)), (3, (cfg.j_min, cfg.j_max))):
            box |= (X[:, idx] < lo - tol_box) | (X[:, idx] > hi + tol_box)
    out["box_violation_steps"] = int(box.sum())
    out["v_negative"] = int(trace.v_negative)
    excess = (x[drv, 1] - trace.speed_limit[drv]) if k else np.zeros(0)
    out["speed_limit_violation_steps"] = int(np.sum(excess > tol_speed))
    out["max_speed_excess_mps"] = float(max(0.0, excess.max())) if excess.size else 0.0
    out["non_success"] = int(np.sum(~trace.success))
    out["fallbacks"] = int(np.sum(trace.fallback))
    out["planner_errors"] = int(trace.planner_errors)
    ts = timing_stats(trace.solve_time_s)
    for key in ("mean", "median", "p95", "max"):
        out[f"plan_time_{key}_ms"] = ts[f"{key}_ms"]
    return out


def _combine(rule: str, values: Sequence[Any]) -> Any:
    vals = [v for v in values if v is not None and not (isinstance(v, float) and math.isnan(v))]
    if not vals:
        return None
    if rule == "mean":
        return float(np.mean(vals))
    if rule == "sum":
        total = sum(vals)
        return int(total) if all(isinstance(v, (int, np.integer)) for v in vals) else float(total)
    if rule == "min":
        return float(min(vals))
    if rule == "max":
        return float(max(vals))
    raise ValueError(f"unknown aggregation rule {rule!r}")


def aggregate_rows(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Combine the metrics of several runs (dicts with the ``AGGREGATION`` keys) into one dict:
    ``scenarios`` (count), every key by its rule, and ``scenarios_with_collision_<class>`` /
    ``scenarios_with_collision`` (runs with at least one collision)."""
    out: dict[str, Any] = {"scenarios": len(rows)}
    for key, rule in AGGREGATION.items():
        out[key] = _combine(rule, [r.get(key) for r in rows])
    for c in COLLISION_CLASSES:
        out[f"scenarios_with_collision_{c}"] = int(sum(1 for r in rows if (r.get(f"collision_{c}") or 0) > 0))
    out["scenarios_with_collision"] = int(sum(1 for r in rows if (r.get("collisions") or 0) > 0))
    return out


def aggregate(rows: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per planner: ``{"all": aggregate_rows(...), "by_kind": {kind: aggregate_rows(...)}}``.

    ``rows``: one dict per (scenario, planner) run with ``"planner"``, ``"kind"`` and the per-run metric
    keys (plus ``d_s``, ``d_v``, ``d_a`` against the reference; None for the reference itself). The
    paper's Avg ||Δs|| is ``aggregate(rows)[planner]["all"]["d_s"]``.
    """
    planners: dict[str, list] = {}
    for r in rows:
        planners.setdefault(str(r["planner"]), []).append(r)
    out = {}
    for name, rs in planners.items():
        kinds: dict[str, list] = {}
        for r in rs:
            kinds.setdefault(str(r.get("kind", "")), []).append(r)
        out[name] = {"all": aggregate_rows(rs), "by_kind": {k: aggregate_rows(v) for k, v in sorted(kinds.items())}}
    return out
