"""``plannetx_safe``: a learned planner behind a safety filter and a fallback chain.

The paper names a safety filter as future work; a planner that is put in a car needs one. Per plan:

1. the learned plan (any learned backend: ``model=``), accepted when it passes the check of the OCP's
   rows (:func:`plannetx_ros.core.constraints.check_plan`: v >= 0, the v/a/j boxes, the speed limit,
   the safety distance within the tolerances of ``core/constraints.py``) -> ``solver_status="network"``;
2. otherwise the MPC on the same problem (globally optimal; warm-started from its own previous
   solution shifted by one stage when that matches, else from the rejected learned plan: the
   paper's "MPC warm start", ``MpcPlanner.plan(problem, guess=...)``; the status names the start) ->
   ``solver_status="mpc_<its status>"``; its ``success`` is the MPC's (False where a violation is
   unavoidable, with the MPC's reason). Where the MPC's first control would leave the ego no way to
   stop without reversing (the OCP bounds v at the stages only, so near standstill its first snap
   can take v below 0 within the next step), that control is raised to the learned plans' stop bound
   (``dynamics.project_control``), the braking plan follows it, the plan is checked again and the
   message says so;
3. otherwise (the MPC failed, or did not answer within ``budget_s``) the braking plan ->
   ``solver_status="braking"``, ``success=False``, ``fallback_used=True``.

The status message always says which stage produced the plan and why the earlier ones were not
used. Time budget: with ``budget_s > 0`` the MPC runs with the time left of ``budget_s`` after the
call started as its time limit (``MpcPlanner.plan(time_limit_s=...)``, enforced inside the C
branch-and-bound before each convex solve and retry: the answer comes within the budget plus at most
one IPM attempt, about 2 ms); a search cut short gives the braking plan and says so. The MPC runs in
the caller's thread, so the chain pays no thread hand-off per MPC call. Without a C compiler the MPC
is CasADi + IPOPT, whose search checks the limit between solves only (a warning says so at start-up).
``budget_s = 0`` runs the MPC without a limit (deterministic: results do not depend on the
machine's speed).
"""
from __future__ import annotations

import dataclasses
import logging
import math
import time
from typing import Any, Optional

import numpy as np

from ..canonical import canonical_problem
from ..config import OcpConfig
from ..constraints import check_plan
from ..dynamics import box_limits, project_control, step, stop_margin
from ..types import Plan, PlanningProblem, PlanStatus
from .fallback import braking_plan

log = logging.getLogger(__name__)

STAGES = ("network", "mpc", "braking")
_START_TEXT = {"guess": "started from the learned plan", "shifted": "started from its previous solution, shifted",
               "cold": "cold start"}


@dataclasses.dataclass(frozen=True)
class SafeChainConfig:
    """model: the learned backend that plans first (``plannetx``, ``plannetx_enc``, ``plannetx_lu``,
    ``bc``); checkpoint: its checkpoint (None = shipped); engine: its inference engine; budget_s [s]:
    the MPC stage's time budget from the start of the call (0 = none); name: the backend name
    in statuses."""

    model: str = "plannetx"
    checkpoint: Optional[str] = None
    engine: str = "native"
    budget_s: float = 0.1
    name: str = "plannetx_safe"

    def __post_init__(self) -> None:
        from .learned import BACKENDS, ENGINES

        if self.model not in BACKENDS:
            raise ValueError(f"SafeChainConfig.model must be one of {BACKENDS}, got {self.model!r}")
        if self.engine not in ENGINES:
            raise ValueError(f"SafeChainConfig.engine must be one of {ENGINES}, got {self.engine!r}")
        b = self.budget_s
        if isinstance(b, bool) or not isinstance(b, (int, float)) or not (math.isfinite(b) and 0.0 <= b <= 10.0):
            raise ValueError(f"SafeChainConfig.budget_s must be a number in [0, 10] s, got {b!r}")
        object.__setattr__(self, "budget_s", float(b))


class SafePlanner:
    """The fallback chain as a ``Planner`` (see the module docstring). Built once: loads the model and
    the MPC solver."""

    def __init__(self, cfg: OcpConfig, chain: SafeChainConfig) -> None:
        from .learned import LearnedPlanner
        from .mpc import MpcPlanner

        self.config = cfg
        self.chain = chain
        self.name = chain.name
        self.learned = LearnedPlanner(cfg, chain.model, checkpoint=chain.checkpoint, engine=chain.engine)
        self.mpc = MpcPlanner(cfg)
        self._box = box_limits(cfg.a_min, cfg.a_max, cfg.j_min, cfg.j_max)   # the stop bound's a, j boxes
        if chain.budget_s > 0 and self.mpc.engine != "ipm":
            log.warning("%s: the MPC uses the %s engine: its budget of %.3g ms is checked between convex "
                        "solves only, so a plan can take longer", self.name, self.mpc.engine, chain.budget_s * 1e3)
        self.stage_counts = {s: 0 for s in STAGES}

    def reset(self) -> None:
        """Forget the MPC's warm start (the learned model is stateless)."""
        self.mpc.reset()

    def plan(self, problem: PlanningProblem) -> Plan:
        """The first acceptable plan of the chain; ValueError on invalid input."""
        t0 = time.perf_counter()
        first = self.learned.plan(problem)       # validates the problem
        if first.status.success:
            return self._emit(first, t0, "network", first.status.message, success=True)
        why = f"learned plan rejected ({first.status.message})"
        problem = canonical_problem(problem, self.config)
        second, late = self._mpc(problem, None if first.status.fallback_used else first, t0)
        if second is not None and not second[0].status.fallback_used:
            plan, start = second
            st = plan.status
            plan, success, note = self._hold_stop(plan, problem)
            return self._emit(plan, t0, "mpc",
                              f"{why}; MPC plan ({_START_TEXT.get(start, start)}): {st.message}{note}",
                              success=success, solver_status=f"mpc_{st.solver_status}")
        reason = late or f"MPC failed ({second[0].status.message if second is not None else 'no plan'})"
        states, controls = braking_plan(self.config, problem.x0)
        status = PlanStatus(planner=self.name, success=False, solver_status="braking",
                            solve_time_s=time.perf_counter() - t0, fallback_used=True,
                            message=f"safe braking plan: {why}; {reason}")
        self.stage_counts["braking"] += 1
        log.warning("%s: %s", self.name, status.message)
        return Plan(states, controls, status)

    def _hold_stop(self, plan: Plan, problem: PlanningProblem) -> tuple[Plan, bool, str]:
        """(the MPC's plan, its success, '') where its first control leaves the ego a way to stop
        without reversing; else a plan whose first control is raised to the stop bound of the learned
        plans (``dynamics.project_control``, first stage) and which then follows the braking plan
        (the ego is being stopped, and the braking plan never reverses), its success from the MPC's
        and ``check_plan``, and a note for the message. Why: the OCP bounds v at the stages only, so
        near standstill the MPC's first snap can leave the ego in a state from which every control
        reverses it within the next step, which a car would execute as rolling backwards."""
        cfg = self.config
        x0 = np.asarray(problem.x0, dtype=np.float64)
        u0 = float(plan.controls[0])
        if stop_margin(x0, u0, cfg.t_d, cfg.j_max) >= 0.0:
            return plan, plan.status.success, ""
        u1 = project_control(u0, x0, cfg.t_d, *self._box, first=True)
        Xb, Ub = braking_plan(cfg, step(x0, u1, cfg.t_d))
        n = cfg.horizon
        X, U = np.vstack([x0[None], Xb[:n]]), np.concatenate([[u1], Ub[:n - 1]])
        check = check_plan(cfg, X, problem)
        note = (f"; first control raised from {u0:.6g} to {u1:.6g} m/s^4 so that the ego can stop without "
                f"reversing within the step, then the braking plan"
                + ("" if check.ok() else f" ({check.message()})"))
        status = dataclasses.replace(plan.status, max_slack=check.max_slack, max_violation=check.max_hard)
        return Plan(X, U, status), plan.status.success and check.ok(), note

    def _mpc(self, problem: PlanningProblem, guess: Optional[Plan],
             t0: float) -> tuple[Optional[tuple[Plan, str]], str]:
        """((the MPC's plan, its ``last_start``) or None, why there is none: '' when it answered);
        ``guess``: the learned plan the MPC starts from when it has no shifted previous solution."""
        budget = self.chain.budget_s
        if budget <= 0.0:
            return (self.mpc.plan(problem, guess=guess, time_limit_s=0.0), self.mpc.last_start), ""
        left = budget - (time.perf_counter() - t0)
        late = f"MPC did not answer within the budget of {budget * 1e3:.3g} ms"
        if left <= 0.0:
            return None, f"{late} (no time left after the learned plan)"
        plan = self.mpc.plan(problem, guess=guess, time_limit_s=left)
        if plan.status.solver_status == "time_limit":
            return None, f"{late} ({plan.status.convex_solves} convex solves started)"
        return (plan, self.mpc.last_start), ""

    def _emit(self, plan: Plan, t0: float, stage: str, message: str, success: bool,
              solver_status: str = "network") -> Plan:
        self.stage_counts[stage] += 1
        st = plan.status
        status = dataclasses.replace(st, planner=self.name, success=success, solver_status=solver_status,
                                     solve_time_s=time.perf_counter() - t0, message=f"stage {stage}: {message}")
        # the stage's arrays are its own fresh, read-only ones (a Plan never changes): shared, not copied
        return Plan._checked(plan.states, plan.controls, status)


def make_plannetx_safe(cfg: OcpConfig, **kwargs: Any) -> SafePlanner:
    """Factory registered as ``plannetx_safe`` (options: the fields of :class:`SafeChainConfig`)."""
    names = {f.name for f in dataclasses.fields(SafeChainConfig)}
    bad = sorted(set(kwargs) - names)
    if bad:
        raise ValueError(f"plannetx_safe planner: unknown option(s) {bad}; valid options: {sorted(names)}")
    return SafePlanner(cfg, SafeChainConfig(**kwargs))
