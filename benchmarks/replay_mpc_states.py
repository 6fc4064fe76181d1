"""A learned planner's plans on the MPC's own closed-loop states of one scenario, against the MPC's
(a development check: where a closed-loop distance comes from the learned map itself, not from drift).

    .venv/bin/python benchmarks/replay_mpc_states.py KIND SEED [--from K] [--to K] [--stages N]
        [BACKEND[=CHECKPOINT]]

Drives ``make_scenario(KIND, SEED)`` with the MPC; at each step K in [--from, --to] it also plans the
same problem with the learned backend (default ``plannetx``) and prints the first N stages of both
plans (s [m], v [m/s], a [m/s^2], j [m/s^3]), the trajectory MSE between the two plans (all stages,
SI units, as ``plannetx-ros evaluate``) and each plan's status. The closed loop applies the MPC's
control only, so every step sees the state the MPC itself reached.
"""
from __future__ import annotations

import argparse

import numpy as np

from plannetx_ros.core.config import OcpConfig
from plannetx_ros.core.learning.evaluate import evaluate_arrays
from plannetx_ros.core.planners import make_planner
from plannetx_ros.core.scenarios.synthetic import GENERATED_KINDS, make_scenario
from plannetx_ros.core.sim.closed_loop import ClosedLoopSim


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("kind", help=f"scenario kind, one of {', '.join(GENERATED_KINDS)}")
    ap.add_argument("seed", type=int, help="scenario seed")
    ap.add_argument("planner", nargs="?", default="plannetx", help="BACKEND or BACKEND=CHECKPOINT (default plannetx)")
    ap.add_argument("--from", dest="first", type=int, default=0, help="first step printed (default 0)")
    ap.add_argument("--to", dest="last", type=int, default=-1, help="last step printed (default: the last)")
    ap.add_argument("--stages", type=int, default=8, help="stages of each plan printed (default 8)")
    args = ap.parse_args()
    if args.kind not in GENERATED_KINDS:
        ap.error(f"kind must be one of {', '.join(GENERATED_KINDS)}, got {args.kind!r}")
    if args.stages < 1:
        ap.error("--stages must be >= 1")
    cfg = OcpConfig()
    name, _, path = args.planner.partition("=")
    try:
        learned = make_planner(name, cfg, **({"checkpoint": path} if path else {}))
    except (ValueError, OSError) as exc:
        ap.error(f"planner {args.planner!r}: {exc}")
    mpc = make_planner("mpc", cfg)
    sim = ClosedLoopSim(make_scenario(args.kind, args.seed, cfg), cfg)
    mpc.reset()
    learned.reset()
    k = 0
    while not sim.done and (args.last < 0 or k <= args.last):
        problem = sim.observe().problem()
        ref, plan = mpc.plan(problem), learned.plan(problem)
        if k >= args.first:
            print(f"step {k} t {sim.t:.1f} s  x0 {np.round(problem.x0, 2)}  {problem.speed_limit}")
            for i in range(min(args.stages, ref.states.shape[0])):
                r, p = ref.states[i], plan.states[i]
                print(f"  {i:2d}  mpc s {r[0]:8.2f} v {r[1]:6.2f} a {r[2]:6.2f} j {r[3]:6.2f}"
                      f"  | {name} s {p[0]:8.2f} v {p[1]:6.2f} a {p[2]:6.2f} j {p[3]:6.2f}")
            mse = evaluate_arrays(plan.states[None], plan.controls[None],
                                  ref.states[None], ref.controls[None])["traj_mse"]
            print(f"  trajectory MSE {mse:.4g}; success mpc {ref.status.success}, {name} {plan.status.success}")
        sim.step(float(ref.controls[0]))
        k += 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
