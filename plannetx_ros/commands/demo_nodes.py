"""`plannetx-ros demo-nodes` (``make demo``): the three nodes in closed loop, as separate processes, on a
few built-in scenarios. Per scenario an MPC run and a run that swaps the backend at runtime in the
middle (mpc -> brake, and mpc -> plannetx when that backend is registered and loads); one bag per run
in the output folder; the summary is read back from the bags (rosbags), never from memory.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import time
from pathlib import Path

DEFAULT_SCENARIOS = "braking_0,speed_limit_down_0,cut_in_1"
OWNED = ("bags", "logs", "compare", "summary.md", "summary.json")  # what a run writes into --out


def _loads(name: str) -> bool:
    from ..core.planners import available_planners, make_planner

    if name not in available_planners():
        return False
    try:
        make_planner(name)
        return True
    except Exception as exc:  # noqa: BLE001 - report and leave it out
        print(f"note: backend {name!r} is registered but does not load ({type(exc).__name__}: {exc}); left out")
        return False


def register(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", type=Path, default=Path("demo_out"), help="output folder (bags, logs, summary)")
    p.add_argument("--scenarios", default=DEFAULT_SCENARIOS, help="comma-separated <kind>_<seed> names")
    p.add_argument("--swap-to", default="auto",
                   help="comma-separated swap targets (auto: brake, plus plannetx if it loads)")
    p.add_argument("--step-period", type=float, default=0.03,
                   help="lockstep pacing, wall s per step (so the swap lands mid-run)")
    p.add_argument("--domain-id", type=int, default=int(os.environ.get("PLANNETX_DEMO_DOMAIN", "57")),
                   help="ROS domain of the demo's nodes ($PLANNETX_DEMO_DOMAIN or 57)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the output folder if an earlier demo-nodes run wrote it (anything else is refused)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..core.config import OcpConfig
    from ..core.scenarios import parse_scenario
    from ..offline import bag_info, compare_runs, run_summary
    from ._ros_client import SwapAt
    from .launch import run_loop

    cfg = OcpConfig()
    scenarios = [parse_scenario(s.strip(), None, cfg) for s in args.scenarios.split(",") if s.strip()]
    targets = [t for t in args.swap_to.split(",") if t] if args.swap_to != "auto" else \
        ["brake"] + (["plannetx"] if _loads("plannetx") else [])
    from ..offline.bagfile import mark_output, prepare_output

    out: Path = args.out
    # refuses anything this command did not write; --overwrite removes only what it writes
    prepare_output(out, args.overwrite, "output folder", OWNED)
    mark_output(out, "demo-nodes")
    (out / "bags").mkdir()
    runs = []
    problems: list[str] = []
    t_start = time.monotonic()
    for sc in scenarios:
        plan = [("mpc", None)] + [("mpc", t) for t in targets]
        for initial, target in plan:
            label = f"{sc.name}__{initial}" + (f"_to_{target}" if target else "")
            bag = out / "bags" / label
            t_swap = round(sc.duration_s / 2 / cfg.t_d) * cfg.t_d
            swap = SwapAt(args.domain_id, t_swap, target) if target else None
            t0 = time.monotonic()
            rcs = run_loop(args.domain_id, sc.name, sc.seed, initial, bag,
                           preload=[initial] + ([target] if target else []),
                           extra={"scenario_player": {"min_step_period_s": args.step_period,
                                                      **({"wait_for_subscribers": 3} if swap else {})}},
                           log_dir=out / "logs" / label, on_started=(lambda g, s=swap: s.start()) if swap else None,
                           timeout=120.0)
            if swap is not None:
                swap.join(5.0)
                swap.stop()
                swap.join(30.0)  # a thread still holding its ROS context at exit aborts the interpreter
                if swap.error or not (swap.result and swap.result[0]):
                    why = swap.error or (swap.result[1] if swap.result else "the scenario ended first")
                    print(f"  swap to {target} failed: {why}")
            print(f"{label:45s} {time.monotonic() - t0:5.1f} s  exit {dict(rcs)}"
                  + "".join(f"\n  problem: {p}" for p in rcs.problems))
            runs.append((sc.name, label, bag))
            problems += [f"{label}: {p}" for p in rcs.problems]
    print(f"\n{len(runs)} runs in {time.monotonic() - t_start:.1f} s; bags in {out / 'bags'}\n")

    # ---- summary, read back from the bags only
    rows = []
    ref = {}
    for scen, label, bag in runs:
        s = run_summary(bag)
        info = bag_info(bag)
        row = s.row()
        row["run"] = label
        row["messages"] = info.total
        if label.endswith("__mpc"):
            ref[scen] = s
        elif scen in ref:
            row.update({k: v for k, v in compare_runs(ref[scen], s).items() if k.startswith("rms")})
        rows.append(row)
    head = ["run", "steps", "plans", "backends", "switch_at_s", "collision", "min_gap_m", "max_speed_excess_mps",
            "final_v_mps", "failed_plans", "timeouts", "rms_s", "rms_v", "rms_a"]
    fmt = lambda v: (f"{v:.2f}" if isinstance(v, float) and math.isfinite(v) else str(v))  # noqa: E731
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        lines.append("| " + " | ".join(fmt(r.get(h, "-")) for h in head) + " |")
    print("\n".join(lines))
    print("\nmedian solve time per backend (ms, from planner/status in the bags):")
    for r in rows:
        print(f"  {r['run']:45s} " + ", ".join(f"{b}: {v:.3f}" for b, v in r["median_solve_ms"].items()))
    print("\nrms_*: RMS difference of the driven s [m], v [m/s], a [m/s^2] to the scenario's mpc run.")
    (out / "summary.md").write_text("\n".join(lines) + "\n")
    (out / "summary.json").write_text(json.dumps(rows, indent=2, default=str))

    # ---- the comparison report of each scenario's runs (the mpc run is the reference)
    from ..offline.compare import compare

    (out / "compare").mkdir()
    reports = []
    for scen in dict.fromkeys(name for name, _, _ in runs):
        bags = [bag for name, _, bag in runs if name == scen]
        compare(bags, out / "compare" / scen, cfg)
        reports.append(out / "compare" / scen / "report.md")
    print("\ncomparison reports (report.md, report.json, plots):")
    for r in reports:
        print(f"  {r}")
    ok = all(r["done"] for r in rows) and not problems
    if not ok:
        print("some runs did not finish or a node failed (see logs/):" + "".join(f"\n  {p}" for p in problems))
    return 0 if ok else 1
