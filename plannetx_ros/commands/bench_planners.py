"""`plannetx-ros bench planners` (old spelling `bench-planners`): planning and policy time, the paper's method.

For each of ``--instances`` random inputs (the training distribution, fixed seed) the planner is
timed ``--reps`` times and the minimum kept (removes additive CPU noise); the table reports the
95 % quantile (and median) over inputs. Planning time = ``plan()`` (the whole 30-step plan);
policy time = the first control only (``first_control`` for learned planners; the MPC needs the
whole solve, so its policy time is its planning time). All planners are measured in the same run.
``--ablation`` additionally times the PlanNetX inference variants (what each step gained).
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

from ._jsonio import dumps


def register(p: argparse.ArgumentParser) -> None:
    p.add_argument("--planners", default="mpc,bc,plannetx,plannetx_enc,plannetx_lu",
                   help="comma-separated planners; missing checkpoints are skipped (default %(default)s)")
    p.add_argument("--instances", type=int, default=1000, help="random inputs (default and paper: %(default)s)")
    p.add_argument("--reps", type=int, default=20,
                   help="repetitions per input, minimum kept (default and paper: %(default)s)")
    p.add_argument("--seed", type=int, default=7, help="seed of the random inputs (default %(default)s)")
    p.add_argument("--ablation", action="store_true", help="also time PlanNetX inference variants")
    p.add_argument("--json", default=None, help="also write the results to this new JSON file (default: none)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --json file")
    p.set_defaults(func=run)


def _min_time(fn, arg, reps: int) -> float:
    best = float("inf")
    for _ in range(reps):
        t0 = time.perf_counter()
        fn(arg)
        dt = time.perf_counter() - t0
        if dt < best:
            best = dt
    return best


def _stats(times) -> dict:
    import numpy as np

    t = np.asarray(times) * 1e3
    return {"p95_ms": float(np.quantile(t, 0.95)), "median_ms": float(np.median(t)), "max_ms": float(t.max())}


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from ..core.config import OcpConfig
    from ..core.planners import make_planner
    from ..core.sampling import sample_problem

    if args.json and Path(args.json).exists() and not args.overwrite:
        raise ValueError(f"--json: {args.json} already exists (pass --overwrite to replace it)")
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover
        pass
    cfg = OcpConfig()
    rng = np.random.default_rng(args.seed)
    problems = [sample_problem(rng, cfg)[0] for _ in range(args.instances)]
    results = {}
    from ._calib import describe, machine_speed

    speed = machine_speed()
    print(describe(speed), flush=True)
    for name in [n.strip() for n in args.planners.split(",") if n.strip()]:
        try:
            planner = make_planner(name, cfg, warm_start=False) if name.startswith("mpc") else make_planner(name, cfg)
        except ValueError as exc:
            print(f"{name}: skipped ({exc})")
            continue
        plan_t = [_min_time(planner.plan, p, args.reps) for p in problems]
        first = getattr(planner, "first_control", None)
        pol_t = [_min_time(first, p, args.reps) for p in problems] if first else plan_t
        results[name] = {"planning": _stats(plan_t), "policy": _stats(pol_t)}
        print(f"{name:14s} planning p95 {results[name]['planning']['p95_ms']:.3f} ms (median "
              f"{results[name]['planning']['median_ms']:.3f})  policy p95 {results[name]['policy']['p95_ms']:.4f} ms "
              f"(median {results[name]['policy']['median_ms']:.4f})", flush=True)
    if args.ablation:
        results["ablation"] = _ablation(cfg, problems[: min(200, len(problems))], args.reps)
    print(f"\n{args.instances} inputs x {args.reps} reps (min), 95 % quantile over inputs [ms]")
    print(f"{'planner':14s} {'planning p95':>13s} {'policy p95':>11s} | paper planning / policy")
    paper = {"mpc": (6.44, 6.44), "bc": (None, 0.06), "plannetx": (2.62, 0.10), "plannetx_enc": (2.79, 0.31),
             "plannetx_lu": (2.61, 0.10)}
    for name, r in results.items():
        if name == "ablation":
            continue
        pp = paper.get(name, (None, None))
        fmt = lambda v: "-" if v is None else f"{v:.2f}"  # noqa: E731
        print(f"{name:14s} {r['planning']['p95_ms']:13.3f} {r['policy']['p95_ms']:11.4f} | {fmt(pp[0])} / {fmt(pp[1])}")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            fh.write(dumps({"instances": args.instances, "reps": args.reps, "seed": args.seed, "results": results,
                            "machine_speed": speed}, indent=1))
    return 0


def _ablation(cfg, problems, reps: int) -> dict:
    """PlanNetX inference variants on the same inputs: what each engineering step gained."""
    import numpy as np
    import torch

    from ..core.learning.dataset import problem_params, solve_instances
    from ..core.learning.models import predict
    from ..core.planners import make_planner

    base = make_planner("plannetx", cfg)
    model = base.model
    inputs = [(np.array(p.x0), problem_params(p, cfg)) for p in problems]

    def torch_autograd(xp):
        x0, P = xp
        predict(model, torch.as_tensor(x0[None], dtype=torch.float32), torch.as_tensor(P[None], dtype=torch.float32))

    def torch_inference(xp):
        with torch.inference_mode():
            torch_autograd(xp)

    variants = {"torch (autograd on)": torch_autograd, "torch inference_mode": torch_inference}
    for dtype in ("float64", "float32"):
        fast = make_planner("plannetx", cfg, engine="numpy", dtype=dtype)._fast
        variants[f"fused numpy {dtype}"] = lambda xp, f=fast: f.plan(*xp)
    fast = make_planner("plannetx", cfg, engine="native")._fast
    variants["fused C kernel float32" if fast.native else "fused (no C compiler)"] = lambda xp, f=fast: f.plan(*xp)
    for keep in (0.5, 0.25):
        pruned = make_planner("plannetx", cfg, engine="native", keep=keep)._fast
        variants[f"C kernel, l1-pruned keep {keep}"] = lambda xp, f=pruned: f.plan(*xp)
    expert = solve_instances(cfg, 300, seed=4242)  # accuracy of each variant vs the MPC (crash-free instances)
    out = {}
    for label, fn in variants.items():
        out[label] = _stats([_min_time(fn, xp, reps) for xp in inputs])
        if label.startswith("torch"):
            with torch.inference_mode():
                X = predict(model, torch.as_tensor(expert.x0, dtype=torch.float32),
                            torch.as_tensor(expert.P, dtype=torch.float32))[0].double().numpy()
        else:
            X = np.stack([fn((expert.x0[i], expert.P[i]))[0] for i in range(len(expert))])
        out[label]["traj_mse_300"] = float(np.mean((X[:, 1:] - expert.X[:, 1:]) ** 2))
        print(f"ablation {label:34s} planning p95 {out[label]['p95_ms']:.3f} ms (median {out[label]['median_ms']:.3f})"
              f"  traj MSE on 300 fresh instances {out[label]['traj_mse_300']:.4f}", flush=True)
    return out
