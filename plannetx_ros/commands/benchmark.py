"""`plannetx-ros benchmark`: the closed-loop benchmark (the paper's Table 2) of several planners on the same
scenarios, against a reference planner's driven trajectories.

Every planner drives every scenario of the suite (the synthetic suite or CommonRoad files) in the
ROS-free closed loop; per scenario x planner one job, its result a file under ``OUT/jobs/`` (an
interrupted run resumes where it stopped; an OUT that holds anything else is refused). Then
``OUT/results.json`` (per-run metrics, distances to the reference, aggregates per planner and scenario
kind, closed-loop solve times, the timing pass), ``OUT/table.md`` (the paper's Table 2 layout with the
paper's numbers beside ours) and PNG plots in ``OUT/plots/``. Metrics: ``core/evaluation/metrics.py``.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
from pathlib import Path

DEFAULT_PLANNERS = "mpc,plannetx,plannetx_enc,plannetx_lu,bc"
MARKER = "plannetx_benchmark"
FORMAT = 1


def register(p: argparse.ArgumentParser) -> None:
    p.add_argument("--suite", default="synthetic",
                   help="'synthetic' (the seeded synthetic suite) or a CommonRoad XML file or folder")
    p.add_argument("--planners", default=DEFAULT_PLANNERS, help="comma-separated registered planner names")
    p.add_argument("--reference", default="mpc", help="planner whose driven trajectories the others are compared to")
    p.add_argument("--out", required=True, help="output folder (new or empty, or a benchmark of the same settings "
                                                "to resume)")
    p.add_argument("--workers", type=int, default=1, help="parallel worker processes (or Ray actors); 1 = serial")
    p.add_argument("--ray", nargs="?", const="local", default=None, metavar="ADDRESS",
                   help="run the jobs as Ray tasks: a local instance with --workers CPUs, or the cluster at ADDRESS")
    p.add_argument("--limit", type=int, default=0, help="only the first LIMIT scenarios of the suite (0 = all; the "
                                                        "synthetic suite interleaves the kinds)")
    p.add_argument("--n", type=int, default=1540, help="size of the synthetic suite (the paper's 1540)")
    p.add_argument("--seed", type=int, default=0, help="first seed of the synthetic suite")
    p.add_argument("--timing-reps", type=int, default=20,
                   help="timing pass: repetitions per problem, minimum kept (the paper's 20; 0 = no timing pass)")
    p.add_argument("--timing-instances", type=int, default=200, help="timing pass: closed-loop problems timed")
    p.add_argument("--worst", type=int, default=3, help="plot this many worst scenarios")
    p.set_defaults(func=run)


def _load_scenarios(args, cfg):
    from ..core.scenarios import synthetic_suite

    if args.suite == "synthetic":
        scenarios = synthetic_suite(args.n, args.seed, cfg, limit=args.limit or None)
        label = f"synthetic (n={args.n}, seed={args.seed})"
    else:
        path = Path(args.suite)
        if not path.exists():
            raise ValueError(f"--suite: {args.suite!r} is neither 'synthetic' nor an existing file or folder")
        try:
            from ..core.scenarios.commonroad import load_commonroad
        except ImportError as exc:
            raise ValueError(f"--suite {args.suite}: the CommonRoad importer is not available ({exc})") from None
        scenarios = load_commonroad(path, cfg)
        if not scenarios:
            raise ValueError(f"--suite: no CommonRoad scenarios in {args.suite}")
        label = str(path.resolve())
    if args.limit:
        scenarios = scenarios[: args.limit]
    return scenarios, label


def _settings(args, cfg, scenarios, label, planners) -> dict:
    ident = hashlib.sha256(json.dumps(
        [[s.name, s.kind, s.duration_s, list(s.ego_x0), s.source, len(s.cars)] for s in scenarios]
    ).encode()).hexdigest()
    return {"suite": label, "scenarios": len(scenarios), "scenario_hash": ident[:16], "planners": planners,
            "reference": args.reference, "ocp_config_hash": cfg.config_hash(), "limit": args.limit}


def _prepare_out(out: Path, settings: dict) -> bool:
    """Create OUT or accept it for a resume; refuse anything else. Returns True when resuming."""
    meta = out / "benchmark.json"
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out}: exists and is not a folder")
    if out.is_dir() and any(out.iterdir()):
        if not meta.is_file():
            raise ValueError(f"--out {out}: folder exists and is not a benchmark output; choose a new or empty folder")
        try:
            old = json.loads(meta.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError):
            raise ValueError(f"--out {out}: benchmark.json is unreadable; choose a new or empty folder") from None
        if old.get(MARKER) != FORMAT or old.get("settings") != settings:
            diff = sorted(k for k in set(settings) | set(old.get("settings", {}))
                          if settings.get(k) != old.get("settings", {}).get(k))
            raise ValueError(f"--out {out}: holds a benchmark of other settings "
                             f"(differs in {', '.join(diff) or 'format'}); "
                             f"use another --out (nothing was overwritten)")
        return True
    out.mkdir(parents=True, exist_ok=True)
    meta.write_text(json.dumps({MARKER: FORMAT, "settings": settings}, indent=1), encoding="utf-8")
    return False


def run(args: argparse.Namespace) -> int:
    from ..core.config import OcpConfig
    from ..core.planners import available_planners, make_planner

    for name in ("workers", "limit", "n", "seed", "timing_reps", "timing_instances", "worst"):
        if getattr(args, name) < 0 or (name in ("workers", "n", "timing_instances") and getattr(args, name) < 1):
            bound = '>= 1' if name in ('workers', 'n', 'timing_instances') else '>= 0'
            raise ValueError(f"--{name.replace('_', '-')} must be {bound}, "
                             f"got {getattr(args, name)}")
    planners = [p.strip() for p in args.planners.split(",") if p.strip()]
    valid = available_planners()
    for p in planners + [args.reference]:
        if p not in valid:
            raise ValueError(f"unknown planner {p!r}; valid planners: {', '.join(valid)}")
    if len(set(planners)) != len(planners):
        raise ValueError(f"--planners: duplicate names in {planners}")
    if args.reference not in planners:
        planners = [args.reference] + planners
    if args.ray is not None:
        try:
            import ray  # noqa: F401
        except ImportError:
            from ..core.parallel import RAY_HINT

            raise ValueError(f"--ray: {RAY_HINT}") from None
    cfg = OcpConfig()
    for p in planners:  # fail fast with one line if a backend cannot be built (missing checkpoint, ...)
        try:
            make_planner(p, cfg)
        except Exception as exc:  # noqa: BLE001 - reported as one line
            raise ValueError(f"planner {p!r} cannot be built: {type(exc).__name__}: {exc}") from None

    scenarios, label = _load_scenarios(args, cfg)
    out = Path(args.out)
    settings = _settings(args, cfg, scenarios, label, planners)
    resumed = _prepare_out(out, settings)

    from tqdm import tqdm

    from ..commands._calib import describe, machine_speed
    from ..core.evaluation import aggregate
    from ..core.evaluation.runner import Job, JobStore, _safe, distance_rows, execute, solve_times, timing_pass

    store = JobStore(out)
    jobs = [Job(sc, p, cfg) for sc in scenarios for p in planners]
    mode = (f"Ray {'local' if args.ray == 'local' else args.ray}, {args.workers} actors" if args.ray is not None
            else "serial" if args.workers == 1 else f"{args.workers} worker processes")
    print(f"benchmark: {len(scenarios)} scenarios x {len(planners)} planners = {len(jobs)} jobs ({mode})"
          + (", resuming" if resumed else ""), file=sys.stderr, flush=True)
    bar = tqdm(total=len(jobs), unit="run", desc="closed loop", file=sys.stderr, dynamic_ncols=True)
    t0 = time.perf_counter()
    ran = execute(jobs, store, workers=args.workers, ray_address=args.ray, progress=bar.update)
    wall = time.perf_counter() - t0
    bar.close()

    records = [store.read(j.key) for j in jobs]
    rows = distance_rows(records, args.reference)
    agg = aggregate(rows)
    times = solve_times(records)
    timing = None
    if args.timing_reps:
        tpath = out / "timing.json"
        tkey = {"reps": args.timing_reps, "instances": args.timing_instances}
        cached = json.loads(tpath.read_text(encoding="utf-8")) if tpath.is_file() else {}
        if cached.get("settings") == tkey:
            timing = cached["timing"]
        else:
            print(f"timing pass: {args.timing_instances} problems x {args.timing_reps} reps per planner",
                  file=sys.stderr, flush=True)
            timing = timing_pass(scenarios, planners, cfg, args.reference, args.timing_instances, args.timing_reps)
            tpath.write_text(json.dumps({"settings": tkey, "timing": timing}, indent=1), encoding="utf-8")
    from ..core.evaluation.metrics import timing_stats
    from ..core.evaluation.runner import _clean

    speed = machine_speed()
    total = wall
    if (out / "results.json").is_file():  # an earlier pass over the same settings (a resume): add its time
        try:
            prev = json.loads((out / "results.json").read_text(encoding="utf-8"))
            total += float(prev.get("wall_time_total_s") or 0.0)
        except (OSError, ValueError, AttributeError):
            pass
    results = _clean({
        MARKER: FORMAT, "settings": settings, "execution": mode, "jobs": len(jobs), "jobs_run": ran,
        "wall_time_s": wall, "wall_time_total_s": total, "machine_speed": speed, "timing": timing,
        "closed_loop_plan_time": {p: timing_stats(t) for p, t in times.items()},
        "aggregate": agg, "runs": rows,
    })
    from ..core.evaluation.tables import PAPER_TABLE2, render

    results["paper_table2"] = PAPER_TABLE2
    (out / "results.json").write_text(json.dumps(results, indent=1), encoding="utf-8")
    table = render(results)
    (out / "table.md").write_text(table, encoding="utf-8")

    from ..core.evaluation import plots

    pdir = out / "plots"
    pdir.mkdir(exist_ok=True)
    for old in pdir.glob("worst_*.png"):  # this command's own plots of an earlier pass over the same settings
        old.unlink()
    by_scenario: dict = {}
    for r in records:
        by_scenario.setdefault(r["scenario"], {})[r["planner"]] = r
    for i, name in enumerate(plots.worst_scenarios(rows, args.reference, args.worst)):
        plots.plot_scenario(pdir / f"worst_{i + 1}_{_safe(name)}.png", name, by_scenario[name])
    plots.plot_distance_distribution(pdir / "distance_s.png", rows, [p for p in planners if p != args.reference])
    plots.plot_time_cdf(pdir / "planning_time_cdf.png", times)
    print(table)
    print(describe(speed))
    print(f"wall time {wall:.1f} s for {ran} jobs ({mode}); results in {out}/results.json, table.md, plots/")
    return 0
