"""PNG plots of a closed-loop benchmark (matplotlib, Agg backend): the worst scenarios over time for every
planner, the distribution of Δs per planner, and the CDF of the closed-loop planning time."""
from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _arr(values) -> np.ndarray:
    return np.array([np.nan if v is None else v for v in values], dtype=np.float64)


def worst_scenarios(rows: Sequence[Mapping], reference: str, count: int) -> list[str]:
    """Names of the ``count`` scenarios with a collision first, then the largest d_s of any non-reference
    planner (ties by name)."""
    score: dict[str, tuple] = {}
    for r in rows:
        coll = r.get("collisions") or 0
        d = r.get("d_s") or 0.0
        prev = score.get(r["scenario"], (0, 0.0))
        score[r["scenario"]] = (max(prev[0], coll), max(prev[1], d))
    ordered = sorted(score, key=lambda n: (-score[n][0], -score[n][1], n))
    return ordered[:count]


def plot_scenario(path: Path, scenario: str, records: Mapping[str, Mapping]) -> None:
    """s, v, a and gap vs safety distance over time [s] of one scenario, one line per planner."""
    plt = _plt()
    fig, axes = plt.subplots(4, 1, figsize=(8, 10), sharex=True)
    for i, (planner, rec) in enumerate(sorted(records.items())):
        tr = rec["trace"]
        t = _arr(tr["t"])
        color = f"C{i}"
        axes[0].plot(t, _arr(tr["s"]), color=color, label=planner)
        axes[1].plot(t, _arr(tr["v"]), color=color)
        axes[2].plot(t, _arr(tr["a"]), color=color)
        axes[3].plot(t, _arr(tr["gap"]), color=color, label=f"{planner} gap")
        axes[3].plot(t, _arr(tr["safety_distance"]), color=color, linestyle="--", label=f"{planner} safety dist.")
        if i == 0:
            axes[0].plot(t, _arr(tr["lead_s"]), color="k", linestyle=":", label="lead rear")
            axes[1].step(t, _arr(tr["speed_limit"]), color="k", linestyle=":", where="post", label="speed limit")
    axes[0].set_ylabel("s [m]")
    axes[1].set_ylabel("v [m/s]")
    axes[2].set_ylabel("a [m/s²]")
    axes[3].set_ylabel("gap [m]")
    axes[3].set_xlabel("t [s]")
    axes[3].axhline(0.0, color="r", linewidth=0.8)
    axes[0].legend(fontsize=7, loc="upper left")
    axes[1].legend(fontsize=7, loc="best")
    axes[3].legend(fontsize=6, ncol=2, loc="best")
    fig.suptitle(scenario)
    fig.subplots_adjust(left=0.1, right=0.97, top=0.95, bottom=0.06, hspace=0.12)
    fig.savefig(path, dpi=80)
    plt.close(fig)


def plot_distance_distribution(path: Path, rows: Sequence[Mapping], planners: Sequence[str]) -> None:
    """Histogram (log-spaced bins) of the per-scenario d_s [m] of every non-reference planner."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4))
    vals = {p: np.array([r["d_s"] for r in rows if r["planner"] == p and r.get("d_s") is not None]) for p in planners}
    vals = {p: v for p, v in vals.items() if v.size}
    if vals:
        lo = max(1e-4, min(float(np.min(v[v > 0])) if np.any(v > 0) else 1e-3 for v in vals.values()))
        hi = max(float(v.max()) for v in vals.values()) * 1.01 + 1e-9
        bins = np.logspace(np.log10(lo), np.log10(max(hi, lo * 10)), 40)
        for i, (p, v) in enumerate(vals.items()):
            ax.hist(np.clip(v, lo, None), bins=bins, histtype="step", color=f"C{i}",
                    label=f"{p} (mean {v.mean():.2f} m)")
        ax.set_xscale("log")
        ax.legend(fontsize=8)
    ax.set_xlabel("‖Δs‖ per scenario [m] (RMS over steps, vs the reference)")
    ax.set_ylabel("scenarios")
    fig.subplots_adjust(left=0.1, right=0.97, top=0.95, bottom=0.13)
    fig.savefig(path, dpi=80)
    plt.close(fig)


def plot_time_cdf(path: Path, times: Mapping[str, np.ndarray]) -> None:
    """Empirical CDF of the closed-loop per-plan solve time [ms] per planner (log x)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4))
    for i, (p, t) in enumerate(sorted(times.items())):
        t = np.sort(np.asarray(t) * 1e3)
        if t.size:
            ax.plot(t, np.arange(1, t.size + 1) / t.size, color=f"C{i}",
                    label=f"{p} (median {np.median(t):.3f}, p95 {np.quantile(t, 0.95):.3f} ms)")
    ax.set_xscale("log")
    ax.set_xlabel("planning time per step [ms] (closed loop, wall time of plan())")
    ax.set_ylabel("fraction of plans")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.subplots_adjust(left=0.1, right=0.97, top=0.95, bottom=0.13)
    fig.savefig(path, dpi=80)
    plt.close(fig)
