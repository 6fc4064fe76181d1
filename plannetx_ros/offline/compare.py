"""Compare bags: plans aligned by the stamp of the ego state they answer, per bag and pairwise.

Per bag: plans, backends, statuses (solver status counts, non-success, fallbacks), switches, planning
time (``planner/status`` ``solve_time_s``: mean, median, p95, p99, max), and, for a closed-loop run
(a bag with ego states and plans), the benchmark's closed-loop metrics (``core.evaluation.metrics``,
the one definition shared with ``benchmark``: collisions, gaps, safety distance, boxes, limits...).

Pairwise (every pair, the first bag as reference first): over the stamps both bags planned, the
paper's open-loop numbers (``core.learning.evaluate.evaluate_arrays``: trajectory MSE over stages
1..N and the 4 state components, per component too, and the policy MSE of the first control),
the first-control difference (mean |du_0|, max |du_0|), and for closed-loop runs the driven
distances d_s, d_v, d_a (``metrics.trajectory_distance``) over the common stamps.

Outputs in ``out``: ``report.md``, ``report.json`` and PNGs (matplotlib, Agg): ``trajectories.png``
(s, v, a, j over time with the lead and the speed limit), ``gap.png`` (gap against the safety
distance), ``plan_fan.png`` (the plans at chosen times), ``planning_time_cdf.png``.
"""
from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np

from plannetx_ros.core.config import OcpConfig
from plannetx_ros.core.constraints import safety_distance
from plannetx_ros.core.evaluation.metrics import RunTrace, run_metrics, timing_stats, trajectory_distance

from .bag import BagRun, _switches, load_run
from .bagfile import mark_output, prepare_output

PLOTS = ("trajectories.png", "gap.png", "plan_fan.png", "planning_time_cdf.png")
OWNED = ("report.md", "report.json") + PLOTS


def _open_loop(X_hat: np.ndarray, U_hat: np.ndarray, X: np.ndarray, U: np.ndarray) -> dict[str, Any]:
    from plannetx_ros.core.learning.evaluate import evaluate_arrays  # the paper's MSEs, one definition

    return evaluate_arrays(X_hat, U_hat, X, U)


def trace_of(run: BagRun, cfg: OcpConfig) -> Optional[RunTrace]:
    """The closed-loop trace of a run (None when it has fewer than 2 ego states): rows = ego stamps in
    order; lead = the first point of the lead prediction with that stamp (NaN without a lead); the
    speed limit in force at the ego position; success / fallback / solve time of the plan for stamps
    0..K-1 (a missing plan counts as a non-success with NaN time)."""
    stamps = run.stamps
    if stamps.size < 2:
        return None
    ego = np.array([run.ego[s] for s in stamps])
    lead = np.array([run.lead[s][0] if run.lead.get(s) is not None else [np.nan] * 3 for s in stamps])
    lim = np.array([run.limit[s].at(run.ego[s][0]) if s in run.limit else cfg.v_max for s in stamps])
    st = [run.status.get(int(s), {}) for s in stamps[:-1]]
    return RunTrace(t=(stamps - stamps[0]) * 1e-9, ego=ego, lead=lead, speed_limit=lim,
                    success=[v.get("success") == "true" for v in st],
                    fallback=[v.get("fallback_used") == "true" for v in st],
                    solve_time_s=[float(v.get("solve_time_s", "nan")) for v in st])


def bag_stats(run: BagRun, cfg: OcpConfig) -> dict[str, Any]:
    """Per-bag numbers (JSON-ready)."""
    times = [float(v.get("solve_time_s", "nan")) for v in run.status.values()]
    times = [t for t in times if math.isfinite(t)]
    ts = timing_stats(times)
    ts["p99_ms"] = float(np.quantile(np.array(times) * 1e3, 0.99)) if times else None
    solver: dict[str, int] = {}
    for v in run.status.values():
        solver[v.get("solver_status", "?")] = solver.get(v.get("solver_status", "?"), 0) + 1
    backends = run.backends()
    switches, _ = _switches(Path(run.path))
    out: dict[str, Any] = {
        "bag": run.path, "ego_states": len(run.ego), "plans": len(run.plans),
        "unanswered_ego_states": len(set(run.ego) - set(run.plans)),
        "backends": {b: backends.count(b) for b in dict.fromkeys(backends)},
        "solver_status": solver,
        "non_success": sum(v.get("success") != "true" for v in run.status.values()),
        "fallbacks": sum(v.get("fallback_used") == "true" for v in run.status.values()),
        "switches": [{"stamp_s": s * 1e-9, "switch": w} for s, w in switches],
        "invalid_input_events": sum(1 for _, v in run.events if v.get("event") == "invalid_input"),
        "planning_time": ts, "scenario": run.scenario.get("scenario"), "custom_data": run.custom,
    }
    trace = trace_of(run, cfg)
    out["closed_loop"] = run_metrics(trace, cfg) if trace is not None else None
    return out


def pair_stats(a: BagRun, b: BagRun) -> dict[str, Any]:
    """Pairwise numbers of b against a (JSON-ready); None entries where the bags share no stamp."""
    common = sorted((set(a.plans) & set(b.plans)) & (set(a.controls) & set(b.controls)))
    out: dict[str, Any] = {"a": a.name, "b": b.name, "common_plans": len(common)}
    if common:
        Xa = np.stack([a.plans[s] for s in common])
        Xb = np.stack([b.plans[s] for s in common])
        Ua = np.stack([a.controls[s] for s in common])
        Ub = np.stack([b.controls[s] for s in common])
        out["open_loop"] = _open_loop(Xb, Ub, Xa, Ua)
        du = np.abs(Ub[:, 0] - Ua[:, 0])
        out["first_control"] = {"mean_abs": float(du.mean()), "max_abs": float(du.max()),
                                "max_abs_at_s": float(common[int(np.argmax(du))] * 1e-9)}
    else:
        out["open_loop"] = out["first_control"] = None
    ce = sorted(set(a.ego) & set(b.ego))
    if ce:
        d = trajectory_distance(np.stack([a.ego[s] for s in ce]), np.stack([b.ego[s] for s in ce]))
        out["driven"] = {"steps": len(ce), "d_s": d[0], "d_v": d[1], "d_a": d[2]}
    else:
        out["driven"] = None
    return out


@dataclasses.dataclass(frozen=True)
class Comparison:
    """The report's numbers: per bag and pairwise; ``files``: what was written."""

    bags: list[dict[str, Any]]
    pairs: list[dict[str, Any]]
    files: list[str]

    def to_json(self) -> dict[str, Any]:
        return {"bags": self.bags, "pairs": self.pairs}


def _f(v: Any, nd: int = 3) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        if not math.isfinite(v):
            return str(v)
        return f"{v:.{nd}g}" if abs(v) < 1e-3 and v != 0 else f"{v:.{nd}f}"
    return str(v)


def _markdown(c: Comparison, names: Sequence[str]) -> str:
    lines = ["# Bag comparison", "", "## Bags", "",
             "| bag | ego states | plans | unanswered | backends | switches | non-success | fallbacks | "
             "plan time median / p95 / p99 / max [ms] |", "|---|---|---|---|---|---|---|---|---|"]
    for n, b in zip(names, c.bags):
        t = b["planning_time"]
        lines.append(f"| {n} | {b['ego_states']} | {b['plans']} | {b['unanswered_ego_states']} | "
                     + ", ".join(f"{k} ({v})" for k, v in b["backends"].items()) + " | "
                     + (", ".join(f"{s['switch']} at {s['stamp_s']:.2f} s" for s in b["switches"]) or "-")
                     + f" | {b['non_success']} | {b['fallbacks']} | "
                     + " / ".join(_f(t[k]) for k in ("median_ms", "p95_ms", "p99_ms", "max_ms")) + " |")
    closed = [(n, b["closed_loop"]) for n, b in zip(names, c.bags) if b["closed_loop"]]
    if closed:
        keys = ("steps", "collisions", "min_gap_m", "min_time_headway_s", "steps_inside_safety_distance",
                "max_safety_deficit_m", "box_violation_steps", "speed_limit_violation_steps", "max_speed_excess_mps",
                "v_min", "v_max", "a_min", "a_max", "j_min", "j_max")
        lines += ["", "## Driven (closed-loop metrics, core.evaluation.metrics)", "",
                  "| bag | " + " | ".join(keys) + " |", "|---|" + "---|" * len(keys)]
        for n, m in closed:
            lines.append(f"| {n} | " + " | ".join(_f(m.get(k)) for k in keys) + " |")
    if c.pairs:
        lines += ["", "## Pairwise (plans aligned by ego stamp)", "",
                  "| a | b | common plans | trajectory MSE | MSE s / v / a / j | policy MSE | mean / max abs du_0 "
                  "[m/s^4] | driven d_s [m] / d_v [m/s] / d_a [m/s^2] |", "|---|---|---|---|---|---|---|---|"]
        for p in c.pairs:
            ol, fc, dr = p["open_loop"], p["first_control"], p["driven"]
            lines.append(f"| {p['a']} | {p['b']} | {p['common_plans']} | "
                         + (f"{_f(ol['traj_mse'])} | " + " / ".join(_f(ol[f'traj_mse_{k}']) for k in 'svaj')
                            + f" | {_f(ol['policy_mse'])} | {_f(fc['mean_abs'])} / {_f(fc['max_abs'])}"
                            if ol else "- | - | - | -")
                         + " | " + (" / ".join(_f(dr[k]) for k in ("d_s", "d_v", "d_a")) if dr else "-") + " |")
    lines += ["", "Trajectory MSE: mean over common plans, stages 1..N and [s, v, a, j] of (x_b - x_a)^2 (SI); "
              "policy MSE: mean of (u0_b - u0_a)^2 (the paper's definitions, core.learning.evaluate). "
              "d_s, d_v, d_a: RMS of the driven differences over the common ego stamps.", "",
              "Plots: " + ", ".join(f"[{p}]({p})" for p in c.files if p.endswith(".png")), ""]
    return "\n".join(lines)


def _plots(runs: Sequence[BagRun], names: Sequence[str], cfg: OcpConfig, out: Path,
           fan_times: Optional[Sequence[float]]) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    t0 = min(int(r.stamps[0]) for r in runs if r.ego) if any(r.ego for r in runs) else 0
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]

    fig, axes = plt.subplots(4, 1, figsize=(9, 10), sharex=True)
    for i, (r, n) in enumerate(zip(runs, names)):
        if not r.ego:
            continue
        c = colors[i % len(colors)]
        st = r.stamps
        t = (st - t0) * 1e-9
        X = np.array([r.ego[s] for s in st])
        for k, ax in enumerate(axes):
            ax.plot(t, X[:, k], color=c, label=n)
        lead = np.array([r.lead[s][0] if r.lead.get(s) is not None else [np.nan] * 3 for s in st])
        axes[0].plot(t, lead[:, 0], color=c, ls="--", lw=0.8, label=f"{n}: lead rear")
        axes[1].plot(t, lead[:, 1], color=c, ls="--", lw=0.8, label=f"{n}: lead")
        lim = [r.limit[s].at(r.ego[s][0]) if s in r.limit else np.nan for s in st]
        axes[1].step(t, lim, where="post", color=c, ls=":", lw=1.0, label=f"{n}: speed limit")
    for ax, lab in zip(axes, ("s [m]", "v [m/s]", "a [m/s^2]", "j [m/s^3]")):
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
    axes[1].legend(fontsize=7, loc="best")
    axes[-1].set_xlabel("time [s]")
    fig.suptitle("driven trajectories")
    fig.tight_layout()
    fig.savefig(out / "trajectories.png", dpi=110)
    plt.close(fig)
    written.append("trajectories.png")

    fig, ax = plt.subplots(figsize=(9, 4))
    for i, (r, n) in enumerate(zip(runs, names)):
        st = [s for s in r.stamps if r.lead.get(int(s)) is not None]
        if not st:
            continue
        c = colors[i % len(colors)]
        t = (np.array(st) - t0) * 1e-9
        gap = np.array([r.lead[s][0, 0] - r.ego[s][0] for s in st])
        need = safety_distance(cfg, np.array([r.ego[s][1] for s in st]), np.array([r.lead[s][0, 1] for s in st]))
        ax.plot(t, gap, color=c, label=f"{n}: gap")
        ax.plot(t, need, color=c, ls="--", lw=0.9, label=f"{n}: safety distance")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("m")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title("gap to the lead against the safety distance")
    fig.tight_layout()
    fig.savefig(out / "gap.png", dpi=110)
    plt.close(fig)
    written.append("gap.png")

    fig, axes = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
    planned = [sorted(r.plans) for r in runs]
    if fan_times is None:
        ref = next((p for p in planned if p), [])
        fan = [ref[int(i)] for i in np.linspace(0, len(ref) - 1, min(5, len(ref)))] if ref else []
    else:
        fan = [t0 + int(round(x * 1e9)) for x in fan_times]
    for i, (r, n, p) in enumerate(zip(runs, names, planned)):
        c = colors[i % len(colors)]
        for j, want in enumerate(fan):
            if not p:
                break
            s = min(p, key=lambda q: abs(q - want))
            X = r.plans[s]
            t = (s - t0) * 1e-9 + np.arange(X.shape[0]) * cfg.t_d
            for k, ax in enumerate(axes):
                ax.plot(t, X[:, k + 1], color=c, lw=1.0, label=n if j == 0 and k == 0 else None)
                ax.plot(t[:1], X[:1, k + 1], "o", color=c, ms=3)
    axes[0].set_ylabel("planned v [m/s]")
    axes[1].set_ylabel("planned a [m/s^2]")
    axes[1].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle("plans at chosen times (dot: the ego state the plan answers)")
    fig.tight_layout()
    fig.savefig(out / "plan_fan.png", dpi=110)
    plt.close(fig)
    written.append("plan_fan.png")

    fig, ax = plt.subplots(figsize=(7, 4))
    for i, (r, n) in enumerate(zip(runs, names)):
        times = np.sort([float(v.get("solve_time_s", "nan")) * 1e3 for v in r.status.values()])
        times = times[np.isfinite(times) & (times > 0)]
        if times.size:
            ax.step(times, np.arange(1, times.size + 1) / times.size, where="post", color=colors[i % len(colors)],
                    label=n)
    ax.set_xscale("log")
    ax.set_xlabel("planning time [ms] (planner/status solve_time_s)")
    ax.set_ylabel("fraction of plans")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "planning_time_cdf.png", dpi=110)
    plt.close(fig)
    written.append("planning_time_cdf.png")
    return written


def compare(bags: Sequence[str | Path], out: str | Path, cfg: Optional[OcpConfig] = None,
            fan_times: Optional[Sequence[float]] = None, overwrite: bool = False, plots: bool = True) -> Comparison:
    """Compare ``bags`` (the first is the reference); write report.md, report.json and the plots to
    ``out`` (refused if it exists, unless ``overwrite`` and an earlier compare wrote it)."""
    cfg = cfg or OcpConfig()
    if not bags:
        raise ValueError("give at least one bag")
    runs = [load_run(b) for b in bags]
    names = [Path(r.path).name for r in runs]
    if len(set(names)) != len(names):  # same folder names under different parents
        names = [f"{i}:{n}" for i, n in enumerate(names)]
    out = Path(out)
    prepare_output(out, overwrite, "output folder", OWNED)
    mark_output(out, "compare")
    per_bag = [bag_stats(r, cfg) for r in runs]
    pairs = [pair_stats(runs[i], runs[j]) for i in range(len(runs)) for j in range(i + 1, len(runs))]
    for p, (ia, ib) in zip(pairs, [(i, j) for i in range(len(runs)) for j in range(i + 1, len(runs))]):
        p["a"], p["b"] = names[ia], names[ib]
    files = _plots(runs, names, cfg, out, fan_times) if plots else []
    c = Comparison(per_bag, pairs, ["report.md", "report.json"] + files)
    (out / "report.json").write_text(json.dumps(c.to_json(), indent=2, default=str))
    (out / "report.md").write_text(_markdown(c, names))
    return c
