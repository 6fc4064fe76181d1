"""Write the MPC's golden-plan regression file (``test/data/golden_plans.npz``, read by test_native.py).

    .venv/bin/python benchmarks/golden_plans.py [--out test/data/golden_plans.npz] [--overwrite]

Problems (default OcpConfig): sampled ones (default and overspeed samplers, each planned cold and
then its next MPC step warm), hand-made ones (standstill behind a stopped lead and without one,
a speed-limit drop and rise ahead, starts above the limit and beyond the acceleration and jerk
bounds, an unavoidable crash) and a closed-loop chain of warm steps through a limit drop behind a
braking lead. Stored per plan: the problem (x0, lead, speed limit, whether the planner was reset
before it), the plan's states and controls, IPM iterations, convex solves, crossing stage, solver
status, success, fallback, global optimality and objective. The solver is deterministic and every
build of it plans bit-identically (core/native.py), so the file pins plans and iteration counts:
regenerate it only for an intended change of the solver, and say why in the commit.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Optional

import numpy as np

from plannetx_ros.core.config import OcpConfig
from plannetx_ros.core.planners.mpc import MpcPlanner
from plannetx_ros.core.prediction import predict_lead
from plannetx_ros.core.sampling import next_step_problem, sample_problem
from plannetx_ros.core.types import PlanningProblem

DEFAULT_OUT = Path(__file__).resolve().parents[1] / "test" / "data" / "golden_plans.npz"


def problems(cfg: OcpConfig) -> list[Optional[PlanningProblem]]:
    """The problems in planning order, each planned after a reset; None: the next MPC step of the
    previous plan (warm)."""
    n, t = cfg.horizon, cfg.t_d
    out: list[Optional[PlanningProblem]] = []
    rng = np.random.default_rng(2026)
    for i in range(24):
        p, _ = sample_problem(rng, cfg, overspeed=bool(i % 2), p_change=0.5)
        out += [p, None]
    stopped = predict_lead(12.0, 0.0, 0.0, n, t, cfg.t_acc)
    braking = predict_lead(40.0, 20.0, -3.0, n, t, cfg.t_acc)
    hand = [
        PlanningProblem(x0=np.zeros(4), lead=stopped),                                  # standstill, lead stopped
        PlanningProblem(x0=np.zeros(4), lead=None, speed_limit=(15.0, 15.0, math.inf)),   # standstill, free road
        PlanningProblem(x0=np.array([0.0, 25.0, 0.0, 0.0]), speed_limit=(30.0, 12.0, 60.0)),   # drop ahead
        PlanningProblem(x0=np.array([0.0, 10.0, 0.0, 0.0]), speed_limit=(12.0, 30.0, 40.0)),   # rise ahead
        PlanningProblem(x0=np.array([0.0, 33.0, 0.0, 0.0]), speed_limit=(20.0, 20.0, math.inf)),  # above the limit
        PlanningProblem(x0=np.array([0.0, 20.0, -7.0, 3.0]), lead=braking),              # a beyond a_min
        PlanningProblem(x0=np.array([0.0, 20.0, 1.0, 9.0]), speed_limit=(25.0, 10.0, 30.0)),  # j beyond j_max
        PlanningProblem(x0=np.array([0.0, 30.0, 0.0, 0.0]), lead=predict_lead(3.0, 0.0, 0.0, n, t, cfg.t_acc)),
        PlanningProblem(x0=np.array([100.0, 20.0, 0.0, 0.0]), speed_limit=(30.0, 10.0, 90.0)),  # past the change
    ]
    out += hand
    # closed loop: 12 warm steps through a limit drop behind a braking lead
    lead = predict_lead(60.0, 22.0, -1.0, n, t, cfg.t_acc)
    out.append(PlanningProblem(x0=np.array([0.0, 24.0, 0.0, 0.0]), lead=lead, speed_limit=(27.0, 14.0, 80.0)))
    out += [None] * 12
    return out


def golden(cfg: OcpConfig) -> dict[str, np.ndarray]:
    """Plan every problem of :func:`problems` with a default MpcPlanner; the arrays the file stores."""
    planner = MpcPlanner(cfg)
    n = cfg.horizon
    rec: dict[str, list] = {k: [] for k in ("x0", "lead", "has_lead", "limit", "reset", "states", "controls",
                                            "iterations", "convex_solves", "crossing_stage", "solver_status",
                                            "success", "fallback_used", "globally_optimal", "objective")}
    prev_problem, prev_plan = None, None
    for problem in problems(cfg):
        reset = problem is not None
        if problem is None:
            assert prev_problem is not None and prev_plan is not None
            problem = next_step_problem(prev_problem, prev_plan.states, cfg.t_d)
        else:
            planner.reset()
        plan = planner.plan(problem)
        sl = problem.speed_limit
        rec["x0"].append(problem.x0)
        rec["lead"].append(np.zeros((n + 1, 3)) if problem.lead is None else problem.lead)
        rec["has_lead"].append(problem.lead is not None)
        rec["limit"].append((sl.v_max_1, sl.v_max_2, sl.s_change))
        rec["reset"].append(reset)
        rec["states"].append(plan.states)
        rec["controls"].append(plan.controls)
        st = plan.status
        rec["iterations"].append(st.iterations)
        rec["convex_solves"].append(st.convex_solves)
        rec["crossing_stage"].append(st.crossing_stage)
        rec["solver_status"].append(st.solver_status)
        rec["success"].append(st.success)
        rec["fallback_used"].append(st.fallback_used)
        rec["globally_optimal"].append(st.globally_optimal)
        rec["objective"].append(st.objective)
        prev_problem, prev_plan = problem, plan
    return {k: np.asarray(v) for k, v in rec.items()} | {"horizon": np.asarray(n)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    ap.add_argument("--overwrite", action="store_true", help="replace an existing file")
    args = ap.parse_args()
    if args.out.exists() and not args.overwrite:
        print(f"error: {args.out} exists (pass --overwrite to replace it)", file=sys.stderr)
        return 2
    data = golden(OcpConfig())
    args.out.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(args.out, **data)
    st = data["solver_status"]
    print(f"{args.out}: {len(st)} plans, IPM iterations {data['iterations'].sum()}, statuses "
          + ", ".join(f"{s} {int((st == s).sum())}" for s in sorted(set(st.tolist())))
          + f", fallbacks {int(data['fallback_used'].sum())}, unsuccessful {int((~data['success']).sum())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
