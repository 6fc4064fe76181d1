"""The learned planner's plans at the MPC's own closed-loop states of one scenario (a development
check: where along a drive the two planners disagree, without the learned planner's own drift).

    .venv/bin/python benchmarks/plans_on_mpc_states.py SCENARIO [--planner plannetx] [--checkpoint CK]
        [--steps K]

SCENARIO: a synthetic name ``<kind>_<seed>`` (e.g. ``speed_limit_down_50011``) or a CommonRoad file.
The MPC drives the scenario (its first control applied each step); at every state both planners are
asked for a plan. Per step: the state, the distance to the speed-limit change, both first controls
[m/s^4] and both plans' speeds at stages 5, 10 and 20 [m/s].
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from plannetx_ros.core.config import OcpConfig
from plannetx_ros.core.planners import make_planner
from plannetx_ros.core.scenarios import parse_scenario
from plannetx_ros.core.sim.closed_loop import ClosedLoopSim


def scenario_of(name: str, cfg: OcpConfig):
    """The scenario named ``<kind>_<seed>`` or read from a CommonRoad file."""
    if Path(name).suffix == ".xml":
        from plannetx_ros.core.scenarios.commonroad import load_commonroad

        return load_commonroad(Path(name), cfg)[0]
    return parse_scenario(name, None, cfg)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario")
    ap.add_argument("--planner", default="plannetx")
    ap.add_argument("--checkpoint", default="")
    ap.add_argument("--steps", type=int, default=0, help="at most this many steps (0 = the whole scenario)")
    args = ap.parse_args()
    cfg = OcpConfig()
    try:
        sc = scenario_of(args.scenario, cfg)
        mpc = make_planner("mpc", cfg)
        other = make_planner(args.planner, cfg, **({"checkpoint": args.checkpoint} if args.checkpoint else {}))
    except (ValueError, OSError) as exc:
        print(f"plans_on_mpc_states: {exc}", file=sys.stderr)
        return 2
    sim = ClosedLoopSim(sc, cfg)
    print(f"{sc.name}: {sc.speed_limit}; columns: step, s, v, a, j, s_change - s | u0 mpc, {args.planner} | "
          "v at stages 5, 10, 20: mpc / learned")
    k = 0
    while not sim.done and (args.steps <= 0 or k < args.steps):
        prob = sim.observe().problem()
        a, b = mpc.plan(prob), other.plan(prob)
        x = a.states[0]
        print(f"{k:3d} {x[0]:7.2f} {x[1]:6.2f} {x[2]:6.2f} {x[3]:6.2f} {sc.speed_limit.s_change - x[0]:8.1f} | "
              f"{a.controls[0]:7.2f} {b.controls[0]:7.2f} | "
              + " ".join(f"{a.states[i, 1]:6.2f}/{b.states[i, 1]:6.2f}" for i in (5, 10, 20))
              + ("" if b.status.success else f" ({b.status.solver_status})"))
        sim.step(float(a.controls[0]))
        k += 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
