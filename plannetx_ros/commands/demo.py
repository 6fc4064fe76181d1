"""`plannetx-ros demo`: the three nodes in closed loop on built-in scenarios (``make demo``), or with
``--plain`` the same scenarios in plain Python through the ROS-free simulator (``core.sim``).

Without ``--plain`` this is ``plannetx-ros demo-nodes`` (its options apply). With ``--plain`` each
scenario of ``--scenarios`` (``core.scenarios``, ``<kind>_<seed>``) runs in ``core.sim.run_closed_loop``
with the ``--planner`` backend; the command prints a per-step table and a summary per scenario.
"""
from __future__ import annotations

import argparse

import numpy as np

from . import demo_nodes


def register(p: argparse.ArgumentParser) -> None:
    demo_nodes.register(p)
    g = p.add_argument_group("plain-Python closed loop (--plain)")
    g.add_argument("--plain", action="store_true", help="run the scenarios in plain Python (core.sim), no ROS nodes")
    g.add_argument("--planner", default="mpc", help="planner backend for --plain (default %(default)s; "
                   "see `plannetx-ros planners`)")
    g.add_argument("--every", type=int, default=5, help="with --plain: print every n-th step (default %(default)s)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.plain:
        return run_plain(args)
    return demo_nodes.run(args)


def run_plain(args: argparse.Namespace) -> int:
    from ..core.config import OcpConfig
    from ..core.planners import make_planner
    from ..core.scenarios import parse_scenario
    from ..core.sim import run_closed_loop

    if args.every < 1:
        raise ValueError(f"--every must be >= 1, got {args.every}")
    cfg = OcpConfig()
    scenarios = [parse_scenario(s.strip(), None, cfg) for s in args.scenarios.split(",") if s.strip()]
    if not scenarios:
        raise ValueError("--scenarios names no scenario")
    planner = make_planner(args.planner, cfg)
    failed = 0
    for sc in scenarios:
        res = run_closed_loop(sc, planner, cfg)
        print(f"\nscenario {sc.name} ({sc.description or sc.kind}): planner {args.planner}, t_d {cfg.t_d} s, "
              f"N {cfg.horizon}, {res.controls.shape[0]} steps")
        print(f"{'t s':>6} {'s m':>8} {'v m/s':>6} {'a':>6} {'j':>6} {'gap m':>7} {'limit':>5} {'ms':>6}  status")
        limits = sc.speed_limit.at(res.ego[:, 0])
        for k, st in enumerate(res.statuses):
            if k % args.every:
                continue
            x = res.ego[k]
            gap = f"{res.gaps[k]:7.1f}" if np.isfinite(res.gaps[k]) else f"{'-':>7}"
            print(f"{res.t[k]:6.1f} {x[0]:8.1f} {x[1]:6.2f} {x[2]:6.2f} {x[3]:6.2f} {gap} {limits[k]:5.0f} "
                  f"{st.solve_time_s * 1e3:6.2f}  {st.solver_status}" + ("" if st.success else f" ({st.message})"))
        times = np.array([st.solve_time_s for st in res.statuses]) * 1e3
        fallbacks = sum(bool(st.fallback_used) for st in res.statuses)
        ok = sum(bool(st.success) for st in res.statuses)
        finite = res.gaps[np.isfinite(res.gaps)]
        over = float(np.max(res.ego[:, 1] - limits))
        print(f"summary {sc.name}: plans successful {ok}/{len(res.statuses)}, fallbacks {fallbacks}, "
              f"collision {'yes' if res.collided else 'no'}")
        print(f"  min gap {finite.min():.2f} m" if finite.size else "  no lead", end="")
        print(f", largest speed above the limit {max(over, 0.0):.3f} m/s, "
              f"a [{res.ego[:, 2].min():.2f}, {res.ego[:, 2].max():.2f}] m/s^2, "
              f"j [{res.ego[:, 3].min():.2f}, {res.ego[:, 3].max():.2f}] m/s^3")
        if times.size:
            print(f"  planning time median {np.median(times):.2f} ms, p95 {np.quantile(times, 0.95):.2f} ms, "
                  f"max {times.max():.2f} ms")
        failed += int(fallbacks > 0 or res.collided)
    return 0 if failed == 0 else 1
