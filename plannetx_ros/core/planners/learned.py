"""Learned planner backends: ``plannetx``, ``plannetx_enc``, ``bc``, ``plannetx_lu``.

Each loads a self-describing checkpoint (default: the one shipped in ``plannetx_ros/models/``;
another by ``checkpoint=PATH``), refuses one made for another OcpConfig, and plans with the fused
roll-out of :mod:`plannetx_ros.core.learning.compress` (no autograd: parameter-only inputs in one
matmul per plan, the 30-step loop in a compiled C kernel, or numpy with ``engine="numpy"``;
``engine="torch"`` runs the torch model under ``torch.inference_mode``, for reference).

Plans: states come from the exact dynamics roll-out of the predicted controls, so a plan is
always dynamically consistent. For ``bc`` the plan is BC re-applied at every stage of its own
roll-out (the paper only uses BC's first control). A non-finite network output (never seen, but
possible far outside the training distribution) gives the safe braking plan with
``success=False`` and ``fallback_used=True``. The plan is not checked against the constraints
(the network imitates them); ``status.max_slack`` reports the largest safety-distance violation
[m] of the plan against the given lead prediction, ``status.max_violation`` the largest violation
of the v, a, j boxes and of the speed limit (the MPC's hard rows) [SI units], and the message says
which. Checkpoints trained with ``project`` clamp every control so that the jerk box always holds
(and the acceleration box whenever the jerk box allows: see ``dynamics.project_control``).
"""
from __future__ import annotations

import logging
import time
from importlib import resources
from pathlib import Path
from typing import Any, Optional

import numpy as np

from ..config import OcpConfig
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
        import torch  # only learned backends import torch

        from ..learning.checkpoint import load_checkpoint
        from ..learning.compress import fast_model
        from ..learning.dataset import problem_params

        path = Path(checkpoint) if checkpoint is not None else shipped_checkpoint(backend)
        if not path.exists():
            raise ValueError(f"no checkpoint for planner {backend!r} at {path}; train one with "
                             f"`plannetx-ros train --model {backend}` and pass checkpoint=PATH")
        self.model, self.meta = load_checkpoint(path, cfg)
        self.name = backend
        self.config = cfg
        self.checkpoint = path
        self.engine = engine
        self._torch = torch
        self._params = problem_params
        self._fast = fast_model(self.model, np.float32 if dtype == "float32" else np.float64, keep,
                                native=(engine == "native"))
        self._box_lo = np.array([cfg.v_min, cfg.a_min, cfg.j_min])
        self._box_hi = np.array([cfg.v_max, cfg.a_max, cfg.j_max])
        # the status checks in C when the kernel is there (one call instead of ~20 numpy operations)
        self._c_check = self._fast._lib if getattr(self._fast, "native", False) else None
        self._c_cfg = np.array([cfg.a_brake, cfg.t_brake, cfg.d_min, cfg.v_min, cfg.a_min, cfg.j_min,
                                cfg.v_max, cfg.a_max, cfg.j_max, 0.0])
        self._c_out = np.zeros(4)
        self._c_ptrs = (self._c_cfg.ctypes.data, self._c_out.ctypes.data)  # buffers live as long as self

    def reset(self) -> None:
        """Stateless: nothing to forget."""

    def _inputs(self, problem: PlanningProblem) -> tuple[np.ndarray, np.ndarray]:
        if not isinstance(problem, PlanningProblem):
            raise ValueError(f"problem must be a PlanningProblem, got {type(problem).__name__}")
        problem.check_horizon(self.config.horizon)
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
        x0, P = self._inputs(problem)
        u = self._fast.first_control(x0, P)
        return u if np.isfinite(u) else float(braking_plan(self.config, x0)[1][0])

    def plan(self, problem: PlanningProblem) -> Plan:
        """The learned plan (see module docstring); raises ValueError on invalid input."""
        t0 = time.perf_counter()
        x0, P = self._inputs(problem)
        X, U = self.predict(x0, P)
        finite, slack, box, limit = self._check(X, U, P, problem.lead is not None)
        if not finite:
            log.warning("%s: non-finite network output, braking plan", self.name)
            X, U = braking_plan(self.config, x0)
            status = PlanStatus(planner=self.name, success=False, solver_status="fallback",
                                solve_time_s=time.perf_counter() - t0, fallback_used=True,
                                message="safe braking plan: non-finite network output")
            return Plan(X, U, status)
        problems = []
        if slack > 1e-3:
            problems.append(f"plan violates the safety distance by up to {slack:.3f} m")
        if box > 1e-6:
            problems.append(f"plan leaves the v/a/j boxes by up to {box:.3g}")
        if limit > 1e-3:
            problems.append(f"plan exceeds the speed limit by up to {limit:.3f} m/s")
        status = PlanStatus(planner=self.name, success=True, solver_status="network",
                            solve_time_s=time.perf_counter() - t0, message="; ".join(problems) or "ok",
                            max_slack=slack, max_violation=max(0.0, box, limit))
        n = self.config.horizon
        if X.shape == (n + 1, 4) and U.shape == (n,) and X.dtype == U.dtype == np.float64:
            return Plan._checked(X, U, status)  # finiteness checked above (X[0] = x0 is validated)
        return Plan(X, U, status)

    def _check(self, X: np.ndarray, U: np.ndarray, P: np.ndarray, has_lead: bool) -> tuple[bool, float, float, float]:
        """(all finite, max safety-distance slack >= 0 [m], max box violation, max speed-limit
        violation) of a plan over stages 1..N; the lead is P's columns 0-1 (the problem's lead)."""
        if self._c_check is not None and X.flags.c_contiguous and U.flags.c_contiguous and P.flags.c_contiguous:
            self._c_cfg[9] = 1.0 if has_lead else 0.0
            out = self._c_out
            self._c_check.plx_check(U.shape[0], X.ctypes.data, U.ctypes.data, P.ctypes.data, *self._c_ptrs)
            return bool(out[0]), max(0.0, float(out[1])) if has_lead else 0.0, float(out[2]), float(out[3])
        if not (np.all(np.isfinite(X)) and np.all(np.isfinite(U))):
            return False, 0.0, 0.0, 0.0
        c = self.config
        s, v = X[1:, 0], X[1:, 1]
        slack = 0.0
        if has_lead:
            need = np.maximum((v * v - P[1:, 1] ** 2) / (2 * c.a_brake) + v * c.t_brake, c.d_min)
            slack = max(0.0, float(np.max(need - (P[1:, 0] - s))))
        box = max(float(np.max(X[1:, 1:] - self._box_hi)), float(np.max(self._box_lo - X[1:, 1:])))
        limit = float(np.max(v - np.where(s < P[1:, 5], P[1:, 3], P[1:, 4])))
        return True, slack, box, limit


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
