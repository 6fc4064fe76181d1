"""Closed-loop distance of learned checkpoints to the MPC, per scenario kind (a development check for
training rounds; `plannetx-ros benchmark` is the full benchmark of the registered backends).

    .venv/bin/python benchmarks/closed_loop_checkpoints.py [--n 110] [--seed S] [--egos K] [--kind KIND]
        [--no-commonroad] BACKEND[=CHECKPOINT] ...

Runs the first N scenarios of the synthetic suite (kinds interleaved; ``--seed``: each kind's seeds from
S on, e.g. 50000 for scenarios that neither the benchmark suite, seeds from 0, nor the aggregation
rounds, seeds from 100000, draw: a held-out set for choosing between checkpoints) and the CommonRoad files in
../shared/data/commonroad (if present) with each planner and the MPC, and prints per kind the mean
of d_s, d_v, d_a (core/evaluation/metrics.py:trajectory_distance), the v = 0 stops, the collisions
(events; and the cars collided with by class: front / cut_in / from_behind) and the share of plans whose
status is not a success. ``--egos K``: also each CommonRoad file
replayed with each of its first K recorded vehicles (by id) of at least 6 s as the ego (kind
``commonroad_egos``; ``load_commonroad(ego_id=...)``): real traffic beyond the files' planning problems.
``--kind KIND``: N scenarios of one generated kind (``make_scenario(KIND, seed + i)``, e.g. a training
kind, which the suite does not hold; seeds the suite would skip, ``suite_accepts``, are kept) instead of
the suite's.
"""
from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np

from plannetx_ros.core.config import OcpConfig
from plannetx_ros.core.evaluation.metrics import trajectory_distance
from plannetx_ros.core.planners import make_planner
from plannetx_ros.core.scenarios.commonroad import load_commonroad, recorded_vehicles
from plannetx_ros.core.scenarios.synthetic import GENERATED_KINDS, make_scenario, synthetic_suite
from plannetx_ros.core.sim import run_closed_loop

CR = Path(__file__).resolve().parents[2] / "shared" / "data" / "commonroad"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("planners", nargs="+", help="BACKEND or BACKEND=CHECKPOINT")
    ap.add_argument("--n", type=int, default=110, help="synthetic suite scenarios (default 110: 10 per kind)")
    ap.add_argument("--seed", type=int, default=0, help="first scenario seed of each kind (default 0: the "
                    "benchmark suite's scenarios)")
    ap.add_argument("--no-commonroad", action="store_true", help="leave out the CommonRoad files")
    ap.add_argument("--egos", type=int, default=0, help="per CommonRoad file, also replay it with each of its "
                    "first K recorded vehicles (>= 6 s) as the ego (default 0)")
    ap.add_argument("--kind", default="", help=f"N scenarios of this kind from --seed on instead of the suite's "
                    f"(one of {', '.join(GENERATED_KINDS)})")
    args = ap.parse_args()
    if args.egos < 0:
        ap.error("--egos must be >= 0")
    if args.egos and args.no_commonroad:
        ap.error("--egos replays the CommonRoad files: it cannot go with --no-commonroad")
    if args.kind and args.kind not in GENERATED_KINDS:
        ap.error(f"--kind must be one of {', '.join(GENERATED_KINDS)}, got {args.kind!r}")
    cfg = OcpConfig()
    if args.kind:
        scenarios = [make_scenario(args.kind, args.seed + i, cfg) for i in range(args.n)]
    else:
        scenarios = synthetic_suite(args.n, seed=args.seed, cfg=cfg) if args.n else []
    if CR.is_dir() and not args.no_commonroad:
        scenarios += load_commonroad(CR, cfg)
        for f in sorted(CR.glob("*.xml")) if args.egos else []:
            for vid in recorded_vehicles(f, min_duration_s=6.0)[:args.egos]:
                try:
                    [sc] = load_commonroad(f, cfg, ego_id=vid)
                except ValueError as exc:   # e.g. a vehicle off the mapped road
                    print(f"skipped: {exc}")
                    continue
                scenarios.append(dataclasses.replace(sc, name=f"{sc.name}_ego{vid}", kind="commonroad_egos"))
    mpc = make_planner("mpc", cfg)
    ref = {s.name: run_closed_loop(s, mpc).ego for s in scenarios}
    for spec in args.planners:
        name, _, path = spec.partition("=")
        planner = make_planner(name, cfg, **({"checkpoint": path} if path else {}))
        rows: dict[str, list] = {}
        t0 = time.perf_counter()
        for s in scenarios:
            r = run_closed_loop(s, planner)
            d = trajectory_distance(ref[s.name], r.ego)
            cls = r.collisions_by_class()
            rows.setdefault(s.kind, []).append((*d, r.count("v_negative"), r.count("collision"),
                                                np.mean([not st.success for st in r.statuses]),
                                                cls["front"], cls["cut_in"], cls["from_behind"]))
        every = np.array([x for v in rows.values() for x in v])
        print(f"== {spec} ({time.perf_counter() - t0:.0f} s): all n={len(every)} ds {every[:, 0].mean():.3f} "
              f"dv {every[:, 1].mean():.3f} da {every[:, 2].mean():.3f} v=0 stops {every[:, 3].sum():.0f} "
              f"collision events {every[:, 4].sum():.0f} (cars front / cut-in / behind {every[:, 6].sum():.0f} / "
              f"{every[:, 7].sum():.0f} / {every[:, 8].sum():.0f}) non-success {every[:, 5].mean():.2f}")
        for kind, v in rows.items():
            v = np.array(v)
            print(f"   {kind:18s} n={len(v):3d} ds {v[:, 0].mean():.3f} dv {v[:, 1].mean():.3f} "
                  f"da {v[:, 2].mean():.3f} v=0 stops {v[:, 3].sum():.0f} collision events {v[:, 4].sum():.0f} "
                  f"(cars {v[:, 6].sum():.0f} / {v[:, 7].sum():.0f} / {v[:, 8].sum():.0f}) "
                  f"non-success {v[:, 5].mean():.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
