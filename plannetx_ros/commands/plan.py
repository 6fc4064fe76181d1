"""`plannetx-ros plan`: solve one planning problem from the command line and print the plan."""
from __future__ import annotations

import argparse
import math

from ._jsonio import dumps


def register(p: argparse.ArgumentParser) -> None:
    p.add_argument("--x0", nargs=4, type=float, metavar=("S", "V", "A", "J"), required=True,
                   help="ego state [m, m/s, m/s^2, m/s^3]")
    p.add_argument("--lead", nargs=3, type=float, metavar=("S", "V", "A"), default=None,
                   help="lead rear state now; predicted with the paper's forward prediction")
    p.add_argument("--limit", nargs=3, type=float, metavar=("V1", "V2", "S_CHANGE"), default=None,
                   help="speed limit v_max_1 until s_change, then v_max_2 (default: v_max, no change)")
    p.add_argument("--planner", default="mpc", help="backend (default mpc)")
    p.add_argument("--config", default=None, help="OcpConfig YAML (default params/ocp.yaml values)")
    p.add_argument("--json", action="store_true",
                   help="print strict JSON instead of a table (non-finite values as null)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from ..core.config import OcpConfig
    from ..core.planners import make_planner
    from ..core.prediction import predict_lead
    from ..core.types import PlanningProblem

    cfg = OcpConfig.from_yaml(args.config) if args.config else OcpConfig()
    lead = None if args.lead is None else predict_lead(*args.lead, cfg.horizon, cfg.t_d, cfg.t_acc)
    limit = tuple(args.limit) if args.limit else (cfg.v_max, cfg.v_max, math.inf)
    problem = PlanningProblem(x0=np.array(args.x0), lead=lead, speed_limit=limit)
    plan = make_planner(args.planner, cfg).plan(problem)
    st = plan.status
    if args.json:
        # non-finite status values (e.g. a learned planner's objective) are written as null
        print(dumps({"states": plan.states, "controls": plan.controls,
                     "status": {k: getattr(st, k) for k in st.__dataclass_fields__}}))
        return 0
    print(f"{'k':>3} {'t s':>5} {'s m':>8} {'v m/s':>7} {'a':>7} {'j':>7} {'u':>8}")
    for k, x in enumerate(plan.states):
        u = f"{plan.controls[k]:8.3f}" if k < plan.horizon else ""
        print(f"{k:3d} {k * cfg.t_d:5.1f} {x[0]:8.2f} {x[1]:7.3f} {x[2]:7.3f} {x[3]:7.3f} {u}")
    print(f"status: {st.solver_status}, success {st.success}, {st.solve_time_s * 1e3:.2f} ms, "
          f"{st.convex_solves} convex solves, {st.iterations} iterations, crossing stage {st.crossing_stage}; "
          f"{st.message}")
    return 0
