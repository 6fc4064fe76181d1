"""The closed-loop metrics on hand-made trajectories with known answers."""
from __future__ import annotations

import math

import numpy as np
import pytest

from plannetx_ros.core.config import OcpConfig
from plannetx_ros.core.evaluation import RUN_KEYS, RunTrace, aggregate, run_metrics, timing_stats, trajectory_distance

CFG = OcpConfig()


def _trace(ego, lead=None, limit=30.0, success=None, fallback=None, times=None, **kw) -> RunTrace:
    ego = np.asarray(ego, dtype=float)
    n = ego.shape[0]
    lead = np.full((n, 3), np.nan) if lead is None else np.asarray(lead, dtype=float)
    k = n - 1
    return RunTrace(t=np.arange(n) * CFG.t_d, ego=ego, lead=lead, speed_limit=limit,
                    success=np.ones(k, bool) if success is None else success,
                    fallback=np.zeros(k, bool) if fallback is None else fallback,
                    solve_time_s=np.full(k, 1e-3) if times is None else times, **kw)


def test_trajectory_distance_is_rms_over_common_steps():
    ref = np.zeros((5, 4))
    other = np.zeros((4, 4))
    other[:, 0] = [0.0, 1.0, 1.0, 2.0]   # squares 0, 1, 1, 4 -> mean 1.5
    other[:, 1] = 2.0                     # constant offset 2
    other[:, 2] = [0.0, 0.0, 0.0, -4.0]  # one step of 4 -> sqrt(16 / 4) = 2
    d_s, d_v, d_a = trajectory_distance(ref, other)
    assert d_s == pytest.approx(math.sqrt(1.5)) and d_v == pytest.approx(2.0) and d_a == pytest.approx(2.0)
    assert trajectory_distance(other, other) == (0.0, 0.0, 0.0)
    assert trajectory_distance(ref, other) == trajectory_distance(other, ref)
    with pytest.raises(ValueError, match="trajectory_distance"):
        trajectory_distance(ref[:, :2], other)
    with pytest.raises(ValueError, match="NaN"):
        trajectory_distance(ref, np.full((3, 4), np.nan))


def test_gap_headway_and_safety_distance():
    # ego at 10 m/s behind a lead standing 30, 25, 20, 15 m ahead at 10 m/s; safety distance = v t_brake = 10 m
    n = 4
    ego = np.zeros((n, 4))
    ego[:, 1] = 10.0
    lead = np.zeros((n, 3))
    lead[:, 0] = [30.0, 25.0, 20.0, 5.0]
    lead[:, 1] = 10.0
    m = run_metrics(_trace(ego, lead), CFG)
    assert set(RUN_KEYS) <= set(m)
    assert m["min_gap_m"] == pytest.approx(5.0)
    assert m["min_time_headway_s"] == pytest.approx(0.5)
    assert m["steps_inside_safety_distance"] == 1          # only the last step: 5 m < 10 m
    assert m["time_inside_safety_distance_s"] == pytest.approx(CFG.t_d)
    assert m["max_safety_deficit_m"] == pytest.approx(5.0)
    assert m["collisions"] == 0 and m["collision_front"] == 0


def test_no_lead_and_collision_derived_from_gap():
    ego = np.zeros((3, 4))
    m = run_metrics(_trace(ego), CFG)
    assert m["min_gap_m"] is None and m["min_time_headway_s"] is None and m["steps_inside_safety_distance"] == 0
    lead = np.zeros((3, 3))
    lead[:, 0] = [5.0, -0.5, -1.0]  # one contact that lasts two steps = one collision
    m = run_metrics(_trace(ego, lead), CFG)
    assert m["collision_front"] == 1 and m["collisions"] == 1 and m["min_gap_m"] == pytest.approx(-1.0)
    m = run_metrics(_trace(ego, lead, collisions={"cut_in": 1, "from_behind": 2}), CFG)
    assert (m["collision_front"], m["collision_cut_in"], m["collision_from_behind"], m["collisions"]) == (0, 1, 2, 3)
    with pytest.raises(ValueError, match="unknown classes"):
        _trace(ego, lead, collisions={"side": 1})


def test_box_speed_limit_status_and_timing_counts():
    ego = np.zeros((5, 4))
    ego[:, 1] = [20.0, 21.0, 25.0, 26.0, 20.0]   # limit 24: two steps above, excess up to 2
    ego[:, 2] = [0.0, 3.5, 0.0, -6.0, 0.0]       # a box [-5, 3]: two steps outside
    ego[:, 3] = [9.0, 0.0, 0.0, 0.0, 0.0]        # initial jerk outside the box does not count (k = 0)
    m = run_metrics(_trace(ego, limit=24.0, success=[True, False, False, True], fallback=[False, True, False, False],
                           times=[1e-3, 2e-3, 3e-3, 4e-3], v_negative=2, planner_errors=1), CFG)
    assert m["speed_limit_violation_steps"] == 2 and m["max_speed_excess_mps"] == pytest.approx(2.0)
    assert m["box_violation_steps"] == 2 and m["a_min"] == -6.0 and m["a_max"] == 3.5 and m["j_max"] == 0.0
    assert m["v_min"] == 20.0 and m["v_max"] == 26.0
    assert (m["non_success"], m["fallbacks"], m["v_negative"], m["planner_errors"]) == (2, 1, 2, 1)
    assert m["plan_time_mean_ms"] == pytest.approx(2.5) and m["plan_time_max_ms"] == pytest.approx(4.0)
    assert m["plan_time_median_ms"] == pytest.approx(2.5)
    assert timing_stats([])["p95_ms"] is None


def test_aggregate_means_sums_and_minima_per_planner_and_kind():
    rows = [
        {"planner": "a", "kind": "x", "d_s": 1.0, "d_v": 0.1, "d_a": 0.0, "collision_front": 1, "collisions": 1,
         "min_gap_m": 3.0, "steps": 10},
        {"planner": "a", "kind": "y", "d_s": 3.0, "d_v": 0.3, "d_a": 0.2, "collision_front": 0, "collisions": 0,
         "min_gap_m": None, "steps": 20},
        {"planner": "ref", "kind": "x", "d_s": None, "d_v": None, "d_a": None, "collisions": 0, "min_gap_m": 7.0,
         "steps": 10},
    ]
    agg = aggregate(rows)
    a = agg["a"]["all"]
    assert a["scenarios"] == 2 and a["d_s"] == pytest.approx(2.0) and a["d_v"] == pytest.approx(0.2)
    assert a["collision_front"] == 1 and a["scenarios_with_collision_front"] == 1 and a["min_gap_m"] == 3.0
    assert a["steps"] == 30
    assert agg["a"]["by_kind"]["y"]["d_s"] == 3.0 and agg["a"]["by_kind"]["y"]["min_gap_m"] is None
    assert agg["ref"]["all"]["d_s"] is None and agg["ref"]["all"]["min_gap_m"] == 7.0


def test_trace_validation_names_the_field():
    ego = np.zeros((3, 4))
    with pytest.raises(ValueError, match="RunTrace.lead"):
        RunTrace(np.arange(3), ego, np.zeros((2, 3)), 30.0, [True] * 2, [False] * 2, [0.0] * 2)
    with pytest.raises(ValueError, match="RunTrace.success"):
        RunTrace(np.arange(3), ego, np.zeros((3, 3)), 30.0, [True] * 3, [False] * 2, [0.0] * 2)
    with pytest.raises(ValueError, match="RunTrace.ego"):
        RunTrace(np.arange(3), np.zeros((3, 3)), np.zeros((3, 3)), 30.0, [True] * 2, [False] * 2, [0.0] * 2)
