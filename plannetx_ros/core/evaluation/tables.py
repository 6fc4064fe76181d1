"""Markdown tables of a closed-loop benchmark: the paper's Table 2 layout with the paper's numbers beside
ours, the safety and constraint metrics, and the distances per scenario kind."""
from __future__ import annotations

from typing import Any, Mapping, Optional, Sequence

# The paper's Table 2 (PlanNetX, L4DC 2024): Avg ||Δs|| [m], ||Δv|| [m/s], ||Δa|| [m/s^2], policy and
# planning time [ms] (95 % quantile, min over 20 repetitions); None = not reported ("-").
PAPER_TABLE2: dict[str, dict[str, Any]] = {   # "label": str, the figures: float or None
    "mpc": {"label": "MPC", "d_s": None, "d_v": None, "d_a": None, "policy_ms": 6.44, "planning_ms": 6.44},
    "bc": {"label": "BC", "d_s": 0.65, "d_v": 0.17, "d_a": 0.05, "policy_ms": 0.06, "planning_ms": None},
    "plannetx": {"label": "PlanNetX", "d_s": 0.24, "d_v": 0.05, "d_a": 0.04, "policy_ms": 0.10, "planning_ms": 2.62},
    "plannetx_enc": {"label": "PlanNetXEnc", "d_s": 0.29, "d_v": 0.05, "d_a": 0.03, "policy_ms": 0.31,
                     "planning_ms": 2.79},
    "plannetx_lu": {"label": "PlanNetX with L^u", "d_s": 2.00, "d_v": 0.56, "d_a": 0.13, "policy_ms": 0.10,
                    "planning_ms": 2.61},
}


def _f(v: Any, digits: int = 2) -> str:
    if v is None:
        return "-"
    if isinstance(v, int):
        return str(v)
    return f"{v:.{digits}f}"


def _pair(ours: Any, paper: Any, digits: int = 2) -> str:
    return f"{_f(ours, digits)} ({_f(paper, digits)})"


def table2(aggregates: Mapping[str, Mapping], timing: Optional[Mapping[str, Mapping]], planners: Sequence[str],
           reference: str) -> str:
    """The paper's Table 2: one row per planner, ours (paper) per cell. Distances are means over
    scenarios of the per-scenario RMS distance to the reference's driven trajectory; times the p95 of
    the timing pass (min over repetitions), '-' where not measured."""
    lines = ["| Method | Avg ‖Δs‖ [m] | Avg ‖Δv‖ [m/s] | Avg ‖Δa‖ [m/s²] | Policy time p95 [ms] | "
             "Planning time p95 [ms] |", "|---|---|---|---|---|---|"]
    for name in planners:
        agg = aggregates.get(name, {}).get("all", {})
        paper = PAPER_TABLE2.get(name, {})
        t = (timing or {}).get(name, {})
        pol = t.get("policy", {}).get("p95_ms") if t else None
        pla = t.get("planning", {}).get("p95_ms") if t else None
        label = paper.get("label", name)
        label = f"{label} (`{name}`)" + (" — reference" if name == reference else "")
        lines.append(f"| {label} | {_pair(agg.get('d_s'), paper.get('d_s'))} | "
                     f"{_pair(agg.get('d_v'), paper.get('d_v'))} | "
                     f"{_pair(agg.get('d_a'), paper.get('d_a'))} | {_pair(pol, paper.get('policy_ms'), 3)} | "
                     f"{_pair(pla, paper.get('planning_ms'), 3)} |")
    return "\n".join(lines)


def safety_table(aggregates: Mapping[str, Mapping], planners: Sequence[str]) -> str:
    """Collisions by class (cars), min gap / time headway, time inside the safety distance, v/a/j box,
    v < 0 and speed-limit violations, non-success, fallback and planner-error counts."""
    head = ("| Planner | scenarios | collisions front / cut-in / from behind | min gap [m] | min THW [s] | "
            "time inside safety dist. [s] | v [m/s] | a [m/s²] | j [m/s³] | box viol. steps | v<0 | "
            "speed-limit viol. steps (max [m/s]) | non-success / fallback / errors (plans) |")
    lines = [head, "|" + "---|" * 13]
    for name in planners:
        a = aggregates.get(name, {}).get("all")
        if not a:
            continue
        lines.append(
            f"| `{name}` | {a['scenarios']} | {a['collision_front']} / {a['collision_cut_in']} / "
            f"{a['collision_from_behind']} | {_f(a['min_gap_m'])} | {_f(a['min_time_headway_s'])} | "
            f"{_f(a['time_inside_safety_distance_s'], 1)} | {_f(a['v_min'], 1)}..{_f(a['v_max'], 1)} | "
            f"{_f(a['a_min'], 2)}..{_f(a['a_max'], 2)} | {_f(a['j_min'], 2)}..{_f(a['j_max'], 2)} | "
            f"{a['box_violation_steps']} | {a['v_negative']} | {a['speed_limit_violation_steps']} "
            f"({_f(a['max_speed_excess_mps'])}) | {a['non_success']} / {a['fallbacks']} / {a['planner_errors']} "
            f"of {a['steps']} |")
    return "\n".join(lines)


def kind_table(aggregates: Mapping[str, Mapping], planners: Sequence[str], reference: str) -> str:
    """Per scenario kind and planner: scenarios, Avg ‖Δs‖ / ‖Δv‖ / ‖Δa‖ and collisions (front/cut-in/behind)."""
    kinds = sorted({k for name in planners for k in aggregates.get(name, {}).get("by_kind", {})})
    others = [p for p in planners if p != reference]
    head = "| kind | n | " + " | ".join(f"`{p}` Δs / Δv / Δa" for p in others) + " | " + \
        " | ".join(f"`{p}` coll." for p in planners) + " |"
    lines = [head, "|" + "---|" * (2 + len(others) + len(planners))]
    for k in kinds:
        cells = []
        n = 0
        for p in others:
            a = aggregates.get(p, {}).get("by_kind", {}).get(k)
            n = max(n, a["scenarios"]) if a else n
            cells.append(f"{_f(a['d_s'])} / {_f(a['d_v'])} / {_f(a['d_a'])}" if a else "-")
        for p in planners:
            a = aggregates.get(p, {}).get("by_kind", {}).get(k)
            n = max(n, a["scenarios"]) if a else n
            cells.append(f"{a['collision_front']}/{a['collision_cut_in']}/{a['collision_from_behind']}" if a else "-")
        lines.append(f"| {k} | {n} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def render(results: Mapping[str, Any]) -> str:
    """table.md of a benchmark's ``results.json`` content."""
    s = results["settings"]
    planners, ref = s["planners"], s["reference"]
    agg, timing = results["aggregate"], results.get("timing")
    n = len({r["scenario"] for r in results["runs"]})
    out = [f"# Closed-loop benchmark: suite `{s['suite']}` ({n} scenarios), reference `{ref}`", "",
           "Cells: ours (paper's Table 2 in brackets; the paper's suite is 1540 CommonRoad scenarios from highD and "
           "synthetic data, ours is the suite named above). ‖Δx‖ of one scenario = sqrt(mean_k (x_k - x_k^ref)^2) over "
           "the steps both runs have; Avg = mean over scenarios.", "",
           table2(agg, timing, planners, ref), ""]
    if timing:
        any_t = next(iter(timing.values()))
        out += [f"Times: the paper's method, {any_t['instances']} closed-loop problems of the reference, min over "
                f"{any_t['reps']} repetitions, 95 % quantile over problems; policy = first control only.", ""]
    else:
        out += ["Times: not measured (`--timing-reps 0`); closed-loop solve times are in results.json.", ""]
    out += ["## Safety and constraints (all scenarios; collisions count cars)", "", safety_table(agg, planners), "",
            "## Per scenario kind", "", kind_table(agg, planners, ref), ""]
    if results.get("machine_speed"):
        m = results["machine_speed"]
        out += [f"Machine speed reference: python loop {m['python_loop_ms']:.0f} ms, 256x256 float32 matvec "
                f"{m['matvec_us']:.1f} us. Wall time {results.get('wall_time_s', 0):.0f} s for "
                f"{results.get('jobs_run', 0)} runs ({results.get('execution', '')}); all passes "
                f"{results.get('wall_time_total_s', results.get('wall_time_s', 0)):.0f} s.", ""]
    return "\n".join(out)
