"""Learned planner backends: ``plannetx``, ``plannetx_enc``, ``bc``, ``plannetx_lu``.

Each loads a self-describing checkpoint (default: the one shipped in ``plannetx_ros/models/``;
another by ``checkpoint=PATH``), refuses one made for another OcpConfig, and plans with the fused
roll-out of :mod:`plannetx_ros.core.learning.fast` (no autograd: parameter-only inputs in one
matmul per plan, the 30-step loop in a compiled C kernel, or numpy with ``engine="numpy"``;
``engine="torch"`` runs the torch model under ``torch.inference_mode``, for reference).

Plans: states come from the exact dynamics roll-out of the predicted controls, so a plan is
always dynamically consistent. For ``bc`` the plan is BC re-applied at every stage of its own
roll-out (the paper only uses BC's first control). A non-finite network output (never seen, but
possible far outside the training distribution) gives the safe braking plan with
``success=False`` and ``fallback_used=True``. Every plan is checked against the OCP's rows with
:func:`plannetx_ros.core.constraints.check_plan` (the one definition the simulator uses too): it is
``success=False`` whenever it breaks a hard row (v >= 0, the v/a/j boxes, the speed limit) by more
than ``HARD_TOL`` (the speed limit: ``SPEED_LIMIT_TOL``) or the safety distance by more than
``SLACK_TOL``, and the message names the rows
and by how much; ``status.max_slack`` is the largest safety-distance violation [m],
``status.max_violation`` the largest hard-row violation [SI units]. The plan is still returned:
wrap the model in ``plannetx_safe`` for a plan that never breaks them. Problems are planned in their
canonical form (:mod:`plannetx_ros.core.canonical`). Checkpoints trained with ``project`` clamp every control
so that the jerk box always holds (and the acceleration box whenever the jerk box allows: see
``dynamics.project_control``).
"""
from __future__ import annotations

import logging
import time
from importlib import resources
from pathlib import Path
from typing import Any, Optional

import numpy as np

from ..canonical import canonical_problem
from ..config import OcpConfig
from ..constraints import check_plan
from ..types import Plan, PlanningProblem, PlanStatus
from .fallback import braking_plan

log = logging.getLogger(__name__)

BACKENDS = ("plannetx", "plannetx_enc", "bc", "plannetx_lu")
ENGINES = ("native", "numpy", "torch")


def shipped_checkpoint(backend: str) -> Path:
    """Path of the checkpoint shipped for ``backend`` (may not exist)."""
    return Path(str(resources.files("plannetx_ros") / "models" / f"{backend}.pt"))


class LearnedPlanner:
    """A trained network as a ``Planner``. Built once (model load + export); ``plan`` allocates no modules.

    cfg: the OcpConfig to plan for (must equal the checkpoint's); backend: one of ``BACKENDS``;
    checkpoint: path (default: shipped); engine: 'native' (default: fused roll-out with the per-step
    loop in a small compiled C kernel; numpy when no C compiler is available), 'numpy' (fused numpy
    roll-out) or 'torch' (the torch model under inference_mode, reference);
    dtype: 'float32' (default) or 'float64' for the numpy engine; keep: fraction of hidden units
    kept by l1-structured pruning (1.0 = none).
    """

    def __init__(self, cfg: OcpConfig, backend: str, checkpoint: Optional[str | Path] = None,
                 engine: str = "native", dtype: str = "float32", keep: float = 1.0) -> None:
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
        if engine not in ENGINES:
            raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
        if dtype not in ("float32", "float64"):
            raise ValueError(f"dtype must be one of ('float32', 'float64'), got {dtype!r}")
        from ..learning.checkpoint import load_checkpoint
        from ..learning.fast import fast_model

        path = Path(checkpoint) if checkpoint is not None else shipped_checkpoint(backend)
        if not path.exists():
            raise ValueError(f"no checkpoint for planner {backend!r} at {path}; train one with "
                             f"`plannetx-ros train --model {backend}` and pass checkpoint=PATH")
        model, meta = load_checkpoint(path, cfg)
        self._bind(cfg, backend, path, model, meta, engine,
                   fast_model(model, np.float32 if dtype == "float32" else np.float64, keep,
                              native=(engine == "native")))

    def _bind(self, cfg: OcpConfig, backend: str, path: Path, model: Any, meta: dict, engine: str,
              fast: Any) -> None:
        """Set what ``plan`` and ``first_control`` use: the one place for every way of loading a
        network (ordinary checkpoints here, compressed artefacts in ``compressed.py``); ``fast``: the
        fused inference (None: ``predict`` and ``_first`` are overridden)."""
        import torch  # only learned backends import torch

        from ..learning.dataset import problem_params

        self.model, self.meta = model, meta
        self.name = backend
        self.config = cfg
        self.checkpoint = path
        self.engine = engine
        self._torch = torch
        self._params = problem_params
        self._fast = fast

    def reset(self) -> None:
        """Stateless: nothing to forget."""

    def _canonical(self, problem: PlanningProblem) -> PlanningProblem:
        if not isinstance(problem, PlanningProblem):
            raise ValueError(f"problem must be a PlanningProblem, got {type(problem).__name__}")
        problem.check_horizon(self.config.horizon)
        return canonical_problem(problem, self.config)

    def _inputs(self, problem: PlanningProblem) -> tuple[np.ndarray, np.ndarray]:
        return np.array(problem.x0, dtype=np.float64), self._params(problem, self.config)

    def predict(self, x0: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Raw prediction X (N+1, 4), U (N,) for x0 (4,) and P (N+1, 6) (may be non-finite)."""
        if self.engine != "torch":
            return self._fast.plan(x0, P)
        from ..learning.models import predict

        torch = self._torch
        with torch.inference_mode():
            X, U = predict(self.model, torch.as_tensor(x0[None], dtype=torch.float32),
                           torch.as_tensor(P[None], dtype=torch.float32))
        X, U = X[0].double().numpy(), U[0].double().numpy()
        X[0] = x0
        return X, U

    def first_control(self, problem: PlanningProblem) -> float:
        """u_0 only [m/s^4] (the paper's policy time); ValueError on invalid input."""
        x0, P = self._inputs(self._canonical(problem))
        u = self._first(x0, P)
        return u if np.isfinite(u) else float(braking_plan(self.config, x0)[1][0])

    def _first(self, x0: np.ndarray, P: np.ndarray) -> float:
        """The raw first control (may be non-finite)."""
        return self._fast.first_control(x0, P)

    def plan(self, problem: PlanningProblem) -> Plan:
        """The learned plan (see module docstring); raises ValueError on invalid input."""
        t0 = time.perf_counter()
        problem = self._canonical(problem)
        x0, P = self._inputs(problem)
        X, U = self.predict(x0, P)
        check = check_plan(self.config, X, problem)  # says whether X is finite too
        if not (check.finite and np.isfinite(U).all()):
            log.warning("%s: non-finite network output, braking plan", self.name)
            X, U = braking_plan(self.config, x0)
            status = PlanStatus(planner=self.name, success=False, solver_status="fallback",
                                solve_time_s=time.perf_counter() - t0, fallback_used=True,
                                message="safe braking plan: non-finite network output")
            return Plan(X, U, status)
        ok = check.ok()  # the message only for a broken plan: most are not
        status = PlanStatus(planner=self.name, success=ok, solver_status="network",
                            solve_time_s=time.perf_counter() - t0, message="ok" if ok else check.message(),
                            max_slack=check.max_slack, max_violation=check.max_hard)
        n = self.config.horizon
        if X.shape == (n + 1, 4) and U.shape == (n,) and X.dtype == U.dtype == np.float64:
            return Plan._checked(X, U, status)  # finiteness checked above (X[0] = x0 is validated)
        return Plan(X, U, status)


def _factory(backend: str):
    def make(cfg: OcpConfig, **kwargs: Any) -> LearnedPlanner:
        allowed = {"checkpoint", "engine", "dtype", "keep"}
        bad = sorted(set(kwargs) - allowed)
        if bad:
            raise ValueError(f"{backend} planner: unknown option(s) {bad}; valid options: {sorted(allowed)}")
        return LearnedPlanner(cfg, backend, **kwargs)
    make.__name__ = f"make_{backend}"
    make.__doc__ = f"Factory of the ``{backend}`` backend (options: checkpoint, engine, dtype, keep)."
    return make


make_plannetx = _factory("plannetx")
make_plannetx_enc = _factory("plannetx_enc")
make_bc = _factory("bc")
make_plannetx_lu = _factory("plannetx_lu")
