"""`plannetx-ros demo --plain`: the MPC in closed loop on a built-in scenario, in plain Python.

Scenario: a lead car 40 m ahead at 25 m/s brakes at 3 m/s^2 from t = 2 s to t = 5 s, holds 16 m/s,
then from t = 8 s accelerates away to 30 m/s; the speed limit drops from 30 to 20 m/s at s = 380 m,
so the ego first brakes for the lead, then follows it and finally slows for the lower limit. The ego applies the first control
of each plan for one step t_d with the exact dynamics. Prints a per-step table and a summary.
"""
from __future__ import annotations

import argparse

import numpy as np


def register(p: argparse.ArgumentParser) -> None:
    p.add_argument("--plain", action="store_true", help="plain-Python closed loop (no ROS nodes)")
    p.add_argument("--planner", default="mpc", help="planner backend (default mpc)")
    p.add_argument("--duration", type=float, default=22.0, help="simulated seconds (default 22)")
    p.add_argument("--every", type=int, default=5, help="print every n-th step (default 5)")
    p.set_defaults(func=run)


def lead_state(t: float) -> tuple[float, float, float]:
    """Lead rear [s, v, a] at time t of the built-in scenario (exact piecewise-constant acceleration)."""
    # (start time, acceleration) phases: cruise, brake 2-5 s, hold, accelerate from 8 s to 30 m/s
    phases = [(0.0, 0.0), (2.0, -3.0), (5.0, 0.0), (8.0, 1.5), (17.333333333333332, 0.0)]
    s, v = 40.0, 25.0
    for (t0, acc), (t1, _) in zip(phases, phases[1:] + [(float("inf"), 0.0)]):
        if t <= t0:
            break
        dt = min(t, t1) - t0
        s, v = s + v * dt + 0.5 * acc * dt * dt, v + acc * dt
        if t <= t1:
            return s, v, acc
    return s, v, 0.0


def run(args: argparse.Namespace) -> int:
    if not args.plain:
        try:
            from . import demo_nodes  # the three-node closed loop, when installed
        except ImportError:
            demo_nodes = None
        if demo_nodes is not None:
            return demo_nodes.run(args)
    return run_plain(args)


def run_plain(args: argparse.Namespace) -> int:
    from ..core import dynamics
    from ..core.config import OcpConfig
    from ..core.planners import make_planner
    from ..core.prediction import predict_lead
    from ..core.types import PlanningProblem

    if args.duration <= 0 or args.every < 1:
        raise ValueError("--duration must be > 0 and --every >= 1")
    cfg = OcpConfig()
    planner = make_planner(args.planner, cfg)
    limit = (30.0, 20.0, 380.0)
    x = np.array([0.0, 25.0, 0.0, 0.0])
    steps = int(round(args.duration / cfg.t_d))
    rows = []
    print(f"closed loop: planner {args.planner}, t_d {cfg.t_d} s, N {cfg.horizon}; lead brakes 2-5 s and leaves from 8 s, "
          f"limit {limit[0]:.0f} -> {limit[1]:.0f} m/s at s = {limit[2]:.0f} m")
    print(f"{'t s':>5} {'s m':>7} {'v m/s':>6} {'a':>6} {'j':>6} {'gap m':>6} {'v_lead':>6} {'limit':>5} "
          f"{'ms':>6} {'solves':>6}  status")
    for i in range(steps + 1):
        t = i * cfg.t_d
        sl, vl, al = lead_state(t)
        lead = predict_lead(sl, vl, al, cfg.horizon, cfg.t_d, cfg.t_acc)
        plan = planner.plan(PlanningProblem(x0=x, lead=lead, speed_limit=limit))
        st = plan.status
        v_lim = limit[0] if x[0] < limit[2] else limit[1]
        rows.append((t, *x, sl - x[0], vl, v_lim, st.solve_time_s, st.convex_solves, st.success, st.fallback_used))
        if i % args.every == 0:
            print(f"{t:5.1f} {x[0]:7.1f} {x[1]:6.2f} {x[2]:6.2f} {x[3]:6.2f} {sl - x[0]:6.1f} {vl:6.2f} "
                  f"{v_lim:5.0f} {st.solve_time_s * 1e3:6.2f} {st.convex_solves:6d}  {st.solver_status}"
                  + ("" if st.success else f" ({st.message})"))
        if i < steps:
            x = dynamics.step(x, plan.controls[0], cfg.t_d)
    a = np.array(rows, dtype=float)
    over = np.max(a[:, 2] - a[:, 7])
    times = a[:, 8] * 1e3
    print("\nsummary")
    print(f"  steps {len(a)}, plans successful {int(a[:, 10].sum())}, fallbacks {int(a[:, 11].sum())}")
    print(f"  min gap to lead {a[:, 5].min():.2f} m, largest speed above the limit {max(over, 0.0):.3f} m/s")
    print(f"  acceleration [{a[:, 3].min():.2f}, {a[:, 3].max():.2f}] m/s^2, jerk [{a[:, 4].min():.2f}, "
          f"{a[:, 4].max():.2f}] m/s^3 (bounds {cfg.a_min}..{cfg.a_max}, {cfg.j_min}..{cfg.j_max})")
    print(f"  planning time median {np.median(times):.2f} ms, p95 {np.quantile(times, 0.95):.2f} ms, "
          f"max {times.max():.2f} ms")
    print(f"  final: s {a[-1, 1]:.1f} m, v {a[-1, 2]:.2f} m/s (limit {a[-1, 7]:.0f}), gap {a[-1, 5]:.1f} m")
    return 0 if a[:, 11].sum() == 0 else 1
