"""Closed-loop data aggregation (DAgger): expert labels on the states a policy itself visits.

Imitation learning drifts off its training distribution in closed loop: the paper's sampler draws
gaps, speeds and leads independently, while a policy driving in traffic visits correlated states
(following at about the safety distance, closing in on a stopped car, a limit just passed) that the
sampler rarely draws, and its own small errors move it further away. The remedy (Ross et al., DAgger,
2011): run the policy in closed loop, label every visited problem with the expert (the MPC), add those
instances to the training data, retrain, repeat.

One pass (:func:`collect`): every scenario is driven by a mixture policy that applies the expert's
first control with probability ``beta`` at each step and the learned policy's otherwise (``beta = 1``:
the expert's own closed-loop states; ``beta = 0``: pure DAgger); the initial ego state can be perturbed
(``perturb``: acceleration and jerk uniform in their boxes, speed scaled by a uniform factor) so that
recoveries are seen too. Every visited problem is planned in its canonical form
(:mod:`plannetx_ros.core.canonical`), labelled by a cold-started MPC (deterministic: the global optimum
does not depend on the warm start) and kept unless the MPC fell back, including instances whose safety
distance is unavoidably violated (a cut-in, a start inside the distance): there the expert's plan is
the hardest admissible braking, which is exactly what a policy must learn, and which the paper's
crash-free sampler never shows it. Positions are shifted so that each instance starts at s = 0 (the
features are shift-invariant, see ``normalize.py``).

Output: a split folder in the format of :mod:`plannetx_ros.core.learning.dataset` (manifest + shards),
so ``dataset.load`` reads it and training mixes it with sampled data (``train_data: a,b``).
"""
from __future__ import annotations

import dataclasses
import json
import logging
import os
from pathlib import Path
from typing import Any, Callable, Optional

import numpy as np

from ..canonical import canonical_problem
from ..config import OcpConfig
from ..types import PlanningProblem
from . import dataset as ds

log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class AggregateConfig:
    """One aggregation pass. kinds: scenario kinds (``core.scenarios.ALL_KINDS`` or ``TRAINING_KINDS``
    names; empty = ``ALL_KINDS``); n_per_kind;
    seed: first scenario seed (keep it away from the benchmark suite's seeds 0..n); beta in [0, 1]: the
    probability of applying the expert's control at a step; perturb: perturb the initial ego state;
    rng_seed: the mixture's and the perturbation's random stream; shard_size."""

    kinds: tuple = ()
    n_per_kind: int = 50
    seed: int = 100_000
    beta: float = 0.0
    perturb: bool = True
    rng_seed: int = 0
    shard_size: int = 5_000

    def __post_init__(self) -> None:
        from ..scenarios import synthetic

        valid = synthetic.GENERATED_KINDS
        kinds = tuple(self.kinds) or tuple(synthetic.ALL_KINDS)
        bad = [k for k in kinds if k not in valid]
        if bad:
            raise ValueError(f"AggregateConfig.kinds: unknown {bad}; valid kinds: {', '.join(valid)}")
        object.__setattr__(self, "kinds", kinds)
        for name in ("n_per_kind", "shard_size"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"AggregateConfig.{name} must be an int >= 1, got {v!r}")
        for name in ("seed", "rng_seed"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ValueError(f"AggregateConfig.{name} must be an int >= 0, got {v!r}")
        if not (isinstance(self.beta, (int, float)) and 0.0 <= self.beta <= 1.0):
            raise ValueError(f"AggregateConfig.beta must be in [0, 1], got {self.beta!r}")


def _perturbed(scenario: Any, rng: np.random.Generator, cfg: OcpConfig) -> Any:
    s, v, a, j = scenario.ego_x0
    x0 = (s, float(max(0.0, v * rng.uniform(0.8, 1.2))), float(rng.uniform(0.6 * cfg.a_min, 0.6 * cfg.a_max)),
          float(rng.uniform(0.5 * cfg.j_min, 0.5 * cfg.j_max)))
    return dataclasses.replace(scenario, ego_x0=x0)


def _shifted(problem: PlanningProblem, X: np.ndarray, cfg: OcpConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x0, P, X) of a problem and its plan moved to s_0 = 0."""
    s0 = float(problem.x0[0])
    x0 = np.array(problem.x0, dtype=np.float64)
    x0[0] = 0.0
    P = ds.problem_params(problem, cfg).copy()
    P[:, 0] -= s0
    P[:, 5] -= s0            # +inf stays +inf
    Xs = np.array(X, dtype=np.float64)
    Xs[:, 0] -= s0
    return x0, P, Xs


def collect(policy: Any, cfg: OcpConfig, acfg: AggregateConfig, expert: Optional[Any] = None,
            progress: Optional[Callable[[int, int], None]] = None) -> dict[str, np.ndarray]:
    """Drive ``acfg``'s scenarios with the mixture of ``policy`` (a core Planner; None = expert only)
    and the MPC; returns the labelled instances as arrays (``dataset.SHARD_KEYS``)."""
    from ..planners import make_planner
    from ..scenarios import make_scenario
    from ..sim import ClosedLoopSim

    expert = expert or make_planner("mpc", cfg, warm_start=False)
    rng = np.random.default_rng(acfg.rng_seed)
    out: dict[str, list] = {k: [] for k in ds.SHARD_KEYS if k != "T"}
    jobs = [(k, acfg.seed + i) for k in acfg.kinds for i in range(acfg.n_per_kind)]
    for done, (kind, seed) in enumerate(jobs):
        scenario = make_scenario(kind, seed, cfg)
        if acfg.perturb:
            scenario = _perturbed(scenario, rng, cfg)
        sim = ClosedLoopSim(scenario, cfg)
        if policy is not None:
            policy.reset()
        while not sim.done:
            problem = canonical_problem(sim.observe().problem(), cfg)
            label = expert.plan(problem)
            st = label.status
            if not st.fallback_used:
                x0, P, X = _shifted(problem, label.states, cfg)
                for key, val in (("x0", x0), ("P", P), ("X", X), ("U", label.controls), ("success", st.success),
                                 ("fallback_used", False), ("max_slack", st.max_slack), ("objective", st.objective),
                                 ("iterations", st.iterations), ("solve_time_s", st.solve_time_s),
                                 ("has_change", problem.speed_limit.has_change), ("has_cutin", False)):
                    out[key].append(val)
            use_expert = policy is None or rng.uniform() < acfg.beta
            u0 = label.controls[0] if use_expert else policy.plan(problem).controls[0]
            sim.step(float(u0))
        if progress is not None:
            progress(done + 1, len(jobs))
    arrays = {k: np.asarray(v) for k, v in out.items()}
    arrays["T"] = np.arange(cfg.horizon) * cfg.t_d
    return arrays


def write_split(out_dir: str | Path, arrays: dict[str, np.ndarray], cfg: OcpConfig, acfg: AggregateConfig,
                source: str) -> dict[str, Any]:
    """Write ``arrays`` as a dataset split folder (manifest + shards) that ``dataset.load`` reads.
    Refuses an existing folder (nothing is overwritten)."""
    out = Path(out_dir)
    if out.exists():
        raise ValueError(f"{out} already exists; aggregation writes a new folder (choose another --out)")
    out.mkdir(parents=True)
    n = int(arrays["x0"].shape[0])
    if n == 0:
        raise ValueError("no instances were collected")
    manifest = {"format_version": ds.FORMAT_VERSION, "split": "train", "kind": "closed_loop_aggregation",
                "n_samples": n, "shard_size": acfg.shard_size, "aggregate": dataclasses.asdict(acfg),
                "policy": source, "ocp_config": cfg.to_dict(), "ocp_config_hash": cfg.config_hash()}
    for i, lo in enumerate(range(0, n, acfg.shard_size)):
        part: dict[str, Any] = {k: (v if k == "T" else v[lo:lo + acfg.shard_size]) for k, v in arrays.items()}
        part["ocp_config_hash"] = np.array(cfg.config_hash())
        tmp = out / f".shard_{i:05d}.tmp.npz"
        np.savez_compressed(tmp, **part)
        os.replace(tmp, out / f"shard_{i:05d}.npz")
    with open(out / "manifest.json", "w", encoding="utf-8") as fh:
        json.dump(manifest, fh, indent=1, default=str)
    slack = arrays["max_slack"]
    return {"instances": n, "unavoidable_slack": int(np.sum(slack > 1e-3)), "path": str(out)}
