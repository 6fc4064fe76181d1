"""The ``mpc`` backend: the global optimum of the longitudinal OCP with a discontinuous speed limit.

Why not a direct port: ``v_k <= v_max(s_k)`` with a jump at ``s_change`` has no useful gradient,
and local SQP converges to a wrong fixed point on ~15 % of the instances with a limit change.

What we do instead. Speeds are >= 0, so s_k is non-decreasing and the stages before the change
form a prefix: for a fixed crossing stage K (first stage at or beyond ``s_change``) the problem is
convex. For a limit that *drops*, stages k < K get v <= v_max_1 and s_k <= s_change and stages
k >= K get v <= v_max_2 (an s-row is not needed there: the lower limit is admissible anywhere).
For a limit that *rises*, stages k < K get v <= v_max_1 (no s-row needed) and stages k >= K get
v <= v_max_2 and s_k >= s_change. The union over K = 1..N+1 of these convex sets is exactly the
feasible set, so the global optimum is the best K.

Branch-and-bound over K: the relaxation R(lo, hi) keeps the rows of stages < lo and >= hi and
relaxes the stages in between to v <= max(v_max_1, v_max_2) without s-rows; it contains every
P(K) with lo <= K <= hi, so its optimum is a lower bound for the whole range. If the relaxed
solution is itself feasible for some P(K) in the range, it is optimal for the range; otherwise
the range is split at the relaxed solution's own crossing stage (kept at least a quarter of the
range from either end, so the depth stays logarithmic), or around the incumbent's K when the
range contains it (that P(K) is solved). Best-first with the incumbent seeded from the previous
MPC step's K (shifted by one stage) or from the root relaxation's crossing; after a plan that
had to violate hard rows the search starts at the previous K instead of the root relaxation. Without
a previous step, a guessed plan (``plan(problem, guess=...)``: the learned plan, the paper's "MPC warm
start") takes its place: the search starts at the guess's K, from its controls. A cold convex solve
starts from the incumbent's controls. The loop runs in C (``plx_bnb``);
``_solve`` is its Python reference (the same solves in the same order). Every convex solve is a
Riccati interior-point solve converged to 1e-8 (KKT); with an incumbent, a solve stops as soon
as a Lagrangian dual bound proves its optimum above it (a valid lower bound at every iterate,
``ConvexOcp.solve(cutoff=...)``). A convex solve that succeeds only with a reduced exact penalty
(a start far beyond a bound) is used as a lower bound, never compared on the wrong scale; if
that leaves a crossing stage open, the status says the plan is not proven. The result is the
global optimum up to the pruning tolerance ``bnb_rel_tol`` (default 1e-9 relative on the
objective).

Optional ``mode="local"`` (not globally optimal; its status says so): a single convex solve of
P(K) for the seeded K, refined by at most ``local_steps`` neighbouring K.
"""
from __future__ import annotations

import dataclasses
import heapq
import inspect
import logging
import math
import time
from typing import Any, Optional

import numpy as np

from ..config import OcpConfig
from ..types import Plan, PlanningProblem, PlanStatus
from ._native import NativeSolverUnavailable
from .convex import ConvexOcp, ConvexResult, SolveFaults
from .fallback import braking_plan

log = logging.getLogger(__name__)

_S_TOL = 1e-7   # m: position tolerance at the change (the closure s <= s_change)
_BRANCHING = {"crossing": 0, "bisect": 1, "hybrid": 2}   # codes of plx_bnb's rule
_KIND = {"none": 0, "drop": 1, "rise": 2}
_GUESS = object()   # _solve: "start from the guess's controls" where the shifted solution would be used


class MpcPlanner:
    """Globally optimal longitudinal MPC. Build once per ``OcpConfig``; ``plan`` is re-entrant per instance.

    Options: ``engine`` 'ipm' (C Riccati interior point, default) or 'casadi' (IPOPT);
    ``warm_start`` (default True): reuse the previous solution shifted by one stage and its
    crossing stage; ``mode`` 'global' (default) or 'local'; ``exact_penalty`` the L1 weight that
    softens hard rows (an input starting beyond a bound still gets the least-violating plan);
    ``branching`` how a range of crossing stages is split: 'hybrid' (default: at the relaxed
    solution's crossing, but each side keeps at least a quarter of the range), 'crossing' (at the
    relaxed crossing: on a closed-loop approach to a big limit drop the ranges then shrink by ~2
    stages per level, measured max 672 IPM iterations per plan vs 425) or 'bisect'; ``bnb`` where
    the branch-and-bound runs: 'native' (default with the ipm engine: in C, ``plx_bnb``) or
    'python' (``_solve``, the reference: the same solves in the same order, tested equal plan for
    plan; always used with the casadi engine and in local mode); ``faults`` a :class:`SolveFaults`
    (fault injection for tests; default none); ``time_limit_s`` [s] the default time limit of a
    plan (0: none; see :meth:`plan`).
    """

    def __init__(self, cfg: OcpConfig, engine: str = "ipm", warm_start: bool = True, mode: str = "global",
                 exact_penalty: float = 1e8, tol: float = 1e-8, max_iter: int = 200,
                 bnb_rel_tol: float = 1e-9, local_steps: int = 2, name: str = "mpc",
                 branching: str = "hybrid", bnb: str = "native", faults: Optional[SolveFaults] = None,
                 time_limit_s: float = 0.0) -> None:
        if mode not in ("global", "local"):
            raise ValueError(f"mode must be one of 'global', 'local', got {mode!r}")
        if not 0 <= bnb_rel_tol < 1e-3:
            raise ValueError(f"bnb_rel_tol must be in [0, 1e-3), got {bnb_rel_tol}")
        if branching not in _BRANCHING:
            raise ValueError(f"branching must be one of 'crossing', 'bisect', 'hybrid', got {branching!r}")
        if bnb not in ("native", "python"):
            raise ValueError(f"bnb must be one of 'native', 'python', got {bnb!r}")
        self.time_limit_s = _check_time_limit("time_limit_s", time_limit_s)
        self.branching = branching
        self.name = name
        self.config = cfg
        self.mode = mode
        self.warm_start = bool(warm_start)
        self.bnb_rel_tol = float(bnb_rel_tol)
        self.local_steps = int(local_steps)
        try:
            self.ocp = ConvexOcp(cfg, engine=engine, exact_penalty=exact_penalty, tol=tol, max_iter=max_iter)
        except NativeSolverUnavailable as exc:
            # no C compiler: the same problem with CasADi + IPOPT (correct, ~50x slower)
            log.warning("mpc: %s; using the CasADi (IPOPT) engine", exc)
            self.ocp = ConvexOcp(cfg, engine="casadi", exact_penalty=min(exact_penalty, 1e6), tol=tol,
                                 max_iter=max_iter)
        self.engine = self.ocp.engine
        self._base = self.ocp.base_bounds()
        self._box_lo = np.array([cfg.v_min, cfg.a_min, cfg.j_min])   # v, a, j (for _true_violation)
        self._box_hi_aj = np.array([cfg.a_max, cfg.j_max])
        self._box_hi = np.array([cfg.v_max, cfg.a_max, cfg.j_max])
        # the C helpers for the small per-solve bookkeeping (ipm engine only; numpy otherwise)
        self._lib = getattr(self.ocp, "_lib", None)
        if self._lib is not None:
            self._p_box_lo, self._p_box_hi = self._box_lo.ctypes.data, self._box_hi.ctypes.data
        # the branch-and-bound in C (ipm engine; the same solves as ``_solve``, its reference)
        self._native = bnb == "native" and self._lib is not None
        self.bnb = "native" if self._native else "python"
        if self._native:
            self.ocp.bnb_opt[:] = (self.bnb_rel_tol, _BRANCHING[branching], _S_TOL, 0.0, 0.0)
            self.ocp.pool()
            self._bnb_out = np.zeros(9)   # see plx_bnb's ``out``
            self._p_bnb_out = self._bnb_out.ctypes.data
        if faults is not None and not isinstance(faults, SolveFaults):
            raise ValueError(f"faults must be a SolveFaults, got {type(faults).__name__}")
        self.faults = faults or SolveFaults()
        self._prev: Optional[tuple[ConvexResult, int, list]] = None  # (result, K, x1 planned as floats)
        self._start = ""   # see last_start

    # ------------------------------------------------------------------ public API
    def reset(self) -> None:
        """Forget the warm start (call when the scenario jumps)."""
        self._prev = None

    @property
    def last_bnb_counts(self) -> Optional[dict[str, int]]:
        """Shortcuts the native branch-and-bound took in the last plan: ``reused`` (relaxations
        answered by a parent's solution) and ``seeded`` (1 if the incumbent was seeded at the previous
        crossing stage); None with the Python branch-and-bound or before the first plan."""
        if not self._native or not self._bnb_out.any():
            return None
        return {"reused": int(self._bnb_out[7]), "seeded": int(self._bnb_out[8])}

    def crossing_stages(self, problem: PlanningProblem) -> range:
        """The crossing stages K a plan of ``problem`` can take: 1..N+1 with a speed-limit change ahead,
        else only 1 (one subproblem)."""
        return range(1, 2) if self._limits(problem)[3] == "none" else range(1, self.config.horizon + 2)

    def solve_crossing(self, problem: PlanningProblem, k: int, cutoff: float = math.inf) -> ConvexResult:
        """The exact convex subproblem P(K) with the speed-limit crossing at stage ``k`` (one of
        :meth:`crossing_stages`), solved cold: the branch-and-bound's building block, for analyses
        and tests (the plan is the best of these)."""
        if k not in self.crossing_stages(problem):
            raise ValueError(f"k must be in {self.crossing_stages(problem)}, got {k}")
        lead = None if problem.lead is None else np.ascontiguousarray(problem.lead[1:, :2])
        return self.ocp.solve(problem.x0, self._bounds(self._limits(problem), k, k), lead, cutoff=cutoff)

    @property
    def last_start(self) -> str:
        """Where the last plan's warm solves started: ``"shifted"`` (the previous MPC step's solution,
        shifted by one stage), ``"guess"`` (the controls and crossing stage of the ``guess`` passed to
        :meth:`plan`) or ``"cold"``; ``""`` before the first plan."""
        return self._start

    def plan(self, problem: PlanningProblem, guess: Optional[Plan] = None,
             time_limit_s: Optional[float] = None) -> Plan:
        """The globally optimal plan of ``problem``; ValueError on invalid input.

        ``guess``: a plan of the same problem (e.g. a learned planner's, rejected by the plan check) to
        start from when there is no shifted previous solution (global mode): the search begins with
        the subproblem at the guess's crossing stage, solved from its controls (slacks and multipliers
        cold), and then bounds the crossing stages on either side (without a change ahead: the one
        convex solve starts from its controls). It changes iterations and time only: the
        branch-and-bound stays global, the plan is the same optimum within the solver's tolerance
        (``last_start`` says which start was used).

        ``time_limit_s`` [s] (None: the instance's ``time_limit_s``; 0: none): no convex solve starts
        once this much time has passed since the call began. A search cut short proves nothing, so
        the plan is then the braking plan with ``solver_status="time_limit"``, ``success=False`` and
        ``fallback_used=True``. The C search checks it before each convex solve and before each of a
        solve's retries, so a plan runs over by at most one IPM attempt (``max_iter`` iterations,
        about 2 ms at the default 200) plus its own bookkeeping; the Python search (the casadi
        engine, ``bnb="python"``, local mode) checks it before each convex solve only."""
        t0 = time.perf_counter()
        cfg = self.config
        problem.check_horizon(cfg.horizon)
        limit = self.time_limit_s if time_limit_s is None else _check_time_limit("time_limit_s", time_limit_s)
        if guess is not None and not (isinstance(guess, Plan) and guess.controls.shape == (cfg.horizon,)):
            raise ValueError(f"guess must be a Plan with {cfg.horizon} controls, got {type(guess).__name__}")
        lead = None if problem.lead is None else np.ascontiguousarray(problem.lead[1:, :2])
        try:
            solve = self._solve_native if self._native and self.mode == "global" else self._solve
            best, k_best, n_solves, iters, exact = solve(problem, lead, guess if self.mode == "global" else None,
                                                         t0 + limit if limit > 0 else 0.0)
        except _TimeLimit as over:
            self._prev = None
            return self._fallback(problem, t0, f"no plan within the time limit of {limit * 1e3:.3g} ms "
                                  f"({over.solves} convex solves started)", over.iters, over.solves,
                                  solver_status="time_limit")
        except Exception as exc:  # a bug or a native failure must never take the caller down
            log.exception("mpc solve raised")
            return self._fallback(problem, t0, f"solver raised {type(exc).__name__}: {exc}")
        # a sum is finite only if every entry is (one reduction instead of two isfinite + all)
        if best is None or not best.ok or not math.isfinite(float(best.X.sum()) + float(best.U.sum())):
            reason = "no solution" if best is None else f"convex solve: {_status_text(best)}"
            self._prev = None
            return self._fallback(problem, t0, reason, iters, n_solves)
        X = best.X.copy()
        X[0] = problem.x0
        viol = self._true_violation(problem, X)
        msgs = []
        success = True
        if best.max_zeta > 1e-3:
            msgs.append(f"safety distance violated by up to {best.max_zeta:.3f} m (unavoidable)")
            success = False
        if viol > 1e-4:
            msgs.append(f"hard bounds violated by up to {viol:.4f} (least-violating plan; infeasible start)")
            success = False
        solver_status = "optimal" if exact else "local"
        if best.penalty < self.ocp.rho:
            msgs.append(f"exact penalty reduced to {best.penalty:.0e} after a numerical failure: "
                        "best plan found, not proven globally optimal")
            exact = False
            solver_status = "reduced_penalty"
        elif not exact and self.mode == "global":
            msgs.append("a crossing stage could be solved only with a reduced exact penalty: "
                        "best plan found, not proven globally optimal")
            solver_status = "reduced_penalty"
        if not exact and self.mode == "local":
            msgs.append("local mode: not proven globally optimal")
        self._prev = (best, k_best, X[1].tolist()) if self.warm_start else None
        status = PlanStatus(planner=self.name, success=success, solver_status=solver_status,
                            solve_time_s=time.perf_counter() - t0, iterations=iters, fallback_used=False,
                            message="; ".join(msgs) or "ok", objective=best.objective,
                            max_slack=best.max_zeta, max_violation=viol, convex_solves=n_solves,
                            crossing_stage=k_best, globally_optimal=exact)
        # X and U checked finite above, fresh copies: skip Plan's own validation (~15 us)
        return Plan._checked(X, best.U.copy(), status)

    # ------------------------------------------------------------------ internals
    def _fallback(self, problem: PlanningProblem, t0: float, reason: str, iters: int = 0, n_solves: int = 0,
                  solver_status: str = "fallback") -> Plan:
        states, controls = braking_plan(self.config, problem.x0)
        log.warning("mpc fallback: %s", reason)
        status = PlanStatus(planner=self.name, success=False, solver_status=solver_status,
                            solve_time_s=time.perf_counter() - t0, iterations=iters, fallback_used=True,
                            message=f"safe braking plan: {reason}", convex_solves=n_solves)
        return Plan(states, controls, status)

    def _limits(self, problem: PlanningProblem) -> tuple[float, float, float, str]:
        """(v1, v2, s_change, kind) with kind 'none' | 'drop' | 'rise'."""
        sl = problem.speed_limit
        v1, v2, sc = sl.v_max_1, sl.v_max_2, sl.s_change
        if not sl.has_change:
            return v1, v1, math.inf, "none"
        if problem.x0[0] >= sc:
            return v2, v2, math.inf, "none"    # already past the change: v2 everywhere
        return v1, v2, sc, ("drop" if v2 < v1 else "rise")

    def _bounds(self, lim: tuple, lo: int, hi: int, out: Optional[np.ndarray] = None) -> np.ndarray:
        """Stage bounds for the relaxation R(lo, hi) (lo == hi: the exact P(K)); rows of stage k are
        index k - 1: stages < lo before the change, stages >= hi after it, the rest relaxed.
        Written into ``out`` (N, 8) when given."""
        v1, v2, sc, kind = lim
        if out is None:
            b = self._base.copy()
        else:
            b = out
            b[:] = self._base
        vmax = self.config.v_max
        if kind == "none":
            b[:, 0] = min(vmax, v1)
            return b
        b[:lo - 1, 0] = min(vmax, v1)
        b[lo - 1:hi - 1, 0] = min(vmax, max(v1, v2))
        b[hi - 1:, 0] = min(vmax, v2)
        if kind == "drop":
            b[:lo - 1, 6] = sc
        else:
            b[hi - 1:, 7] = sc
        return b

    def _crossing_and_sums(self, lim: tuple, X: np.ndarray) -> tuple[int, np.ndarray]:
        """X's first stage at or beyond the change (N + 1: none) and ``_numpy_violation_sums``."""
        n = self.config.horizon
        if self._lib is not None and X.flags.c_contiguous and X.dtype == np.float64:
            v1, v2, sc, kind = lim
            vmax = self.config.v_max
            sums = np.empty((3, n + 1))
            k = self._lib.plx_violation_sums(n, X.ctypes.data, min(vmax, v1), min(vmax, max(v1, v2)),
                                             min(vmax, v2), sc, 1 if kind == "drop" else 2, _S_TOL, sums.ctypes.data)
            return int(k), sums
        return self._numpy_crossing(lim, X), self._numpy_violation_sums(lim, X)

    def _numpy_crossing(self, lim: tuple, X: np.ndarray) -> int:
        s, sc = X[1:, 0], lim[2]
        crossed = np.nonzero(s > sc + _S_TOL)[0] if lim[3] == "drop" else np.nonzero(s >= sc - _S_TOL)[0]
        return (int(crossed[0]) + 1) if crossed.size else self.config.horizon + 1

    def _numpy_violation_sums(self, lim: tuple, X: np.ndarray) -> np.ndarray:
        """(3, N+1) prefix sums over stages of trajectory X's speed/position-row violations if the
        stage is before the change, relaxed, or after it; ``_range_violation`` then gives the L1
        violation of any R(lo, hi) in O(1) (the branch-and-bound asks for several per solve)."""
        v1, v2, sc, kind = lim
        vmax = self.config.v_max
        s, v = X[1:, 0], X[1:, 1]
        per = np.empty((3, s.shape[0]))
        np.maximum(v - min(vmax, v1), 0.0, out=per[0])
        np.maximum(v - min(vmax, max(v1, v2)), 0.0, out=per[1])
        np.maximum(v - min(vmax, v2), 0.0, out=per[2])
        if kind == "drop":
            per[0] += np.maximum(s - sc, 0.0)
        else:
            per[2] += np.maximum(sc - s, 0.0)
        sums = np.zeros((3, s.shape[0] + 1))
        np.cumsum(per, axis=1, out=sums[:, 1:])
        return sums

    def _feasible_k(self, lim: tuple, X: np.ndarray, lo: int, hi: int) -> tuple[int, float, np.ndarray]:
        """Best crossing K in [lo, hi] for trajectory X, the extra L1 violation of P(K) beyond
        R(lo, hi), and X's violation sums."""
        k, sums = self._crossing_and_sums(lim, X)
        k = int(min(max(k, lo), hi))
        extra = _range_violation(sums, k, k) - _range_violation(sums, lo, hi)
        return k, float(max(extra, 0.0)), sums

    def _warm_source(self, problem: PlanningProblem) -> Optional[ConvexResult]:
        """The previous solution, if this problem starts where it planned stage 1 (an MPC step)."""
        if self._prev is None:
            return None
        res, _, x1 = self._prev
        s, v, a, j = problem.x0.tolist()   # floats: ~10x cheaper than numpy on 4 values
        if max(abs(x1[0] - s), abs(x1[1] - v), abs(x1[2] - a), abs(x1[3] - j)) > max(1e-2, 1e-3 * abs(x1[0])):
            # different start (not a shifted MPC step): a shifted guess would mislead; the IPM
            # still accepts it as a starting point, so keep it only if close.
            return None
        return res

    def _warm_for(self, problem: PlanningProblem) -> Optional[tuple]:
        """The previous solution shifted by one stage, if it matches this problem's start."""
        res = self._warm_source(problem)
        if res is None or res.warm is None:   # the casadi engine keeps no interior-point iterate
            return None
        U, E, T, L = res.warm
        # one stage earlier; the last stage repeated (flat per-stage blocks of 1, 10, 21, 21 values)
        return tuple(np.concatenate((a[w:], a[-w:])) for a, w in ((U, 1), (E, 10), (T, 21), (L, 21)))

    def _solve(self, problem: PlanningProblem, lead: Optional[np.ndarray], guess: Optional[Plan] = None,
               deadline: float = 0.0):
        """The branch-and-bound in Python (the reference of ``_solve_native``); ``deadline``: the
        ``time.perf_counter()`` after which no solve starts (0: none; :class:`_TimeLimit` then)."""
        n = self.config.horizon
        lim = self._limits(problem)
        warm: Any = self._warm_for(problem) if self.warm_start else None
        # a guess stands in for the shifted solution: a solve handed ``warm`` starts from its controls
        gu = np.ascontiguousarray(guess.controls) if warm is None and guess is not None else None
        if gu is not None:
            warm = _GUESS
        self._start = "cold" if warm is None else ("guess" if gu is not None else "shifted")
        x0 = problem.x0
        n_solves = 0
        iters = 0
        bnd_buf = self.ocp.bounds_buffer if self.engine == "ipm" else None

        def solve(lo: int, hi: int, ws=None, cutoff: float = math.inf, primal=None) -> ConvexResult:
            nonlocal n_solves, iters
            if deadline and (time.perf_counter() > deadline or 0 < self.faults.time_limit_after <= n_solves):
                raise _TimeLimit(n_solves, iters)
            if ws is _GUESS:
                ws, primal = None, gu
            r = self.ocp.solve(x0, self._bounds(lim, lo, hi, bnd_buf), lead, ws, cutoff, primal,
                               fail=lo == hi == self.faults.fail_crossing)
            n_solves += 1
            iters += r.iterations
            return r

        if lim[3] == "none":
            r = solve(1, 1, warm)
            return r, -1, n_solves, iters, True

        best: Optional[ConvexResult] = None
        k_best = -1
        best_obj = math.inf
        if self.mode == "local" and self._prev is not None and warm is not None and self._prev[1] > 0:
            k_seed = int(min(max(self._prev[1] - 1, 1), n + 1))
            r = solve(k_seed, k_seed, warm)
            if r.ok:
                best, k_best, best_obj = r, k_seed, r.objective

        if self.mode == "local":
            if best is None:
                root = solve(1, n + 1, warm)
                k_seed, _, _ = self._feasible_k(lim, root.X, 1, n + 1)
                r = solve(k_seed, k_seed, root.warm if root.ok else None)
                if r.ok:
                    best, k_best, best_obj = r, k_seed, r.objective
            k_center = k_best
            for dk in range(1, self.local_steps + 1):
                for k in (k_center - dk, k_center + dk):
                    if 1 <= k <= n + 1:
                        r = solve(k, k, best.warm if best is not None else None)
                        if r.ok and r.objective < best_obj:
                            best, k_best, best_obj = r, k, r.objective
            return best, k_best, n_solves, iters, False

        if gu is not None:
            # start at the guess's crossing stage instead of the root relaxation (as after a plan that
            # violated hard rows; measured on the chain's closed-loop MPC calls, IPM iterations per plan
            # p95 / mean 97 / 28.3 -> 83 / 25.8 against solving the root from the guess)
            assert guess is not None
            k_prev, root_cold = self._guess_crossing(lim, guess), True
        else:
            k_prev, root_cold = self._previous_step(warm is not None)
        # best-first branch-and-bound over K in [1, N+1]
        heap: list[tuple[float, int, int, int]] = [(-math.inf, 0, 1, n + 1)]
        open_bounds: list[float] = []   # lower bounds of crossing stages solved only at a reduced penalty
        # node key -> (parent's result, its violation, its violation sums)
        parents: dict[int, tuple[ConvexResult, float, np.ndarray]] = {}
        counter = 1
        if root_cold and k_prev is not None:
            # after a plan that had to violate hard rows the root relaxation is slow (cold: 12-20 IPM
            # iterations) and weak: start from the previous crossing instead, warm, and bound the
            # crossings on either side of it (measured on overspeed warm steps: IPM iterations per
            # plan p95 45 -> 28; on the default sampler 15 -> 18)
            rk = solve(k_prev, k_prev, warm)
            if rk.ok and rk.penalty >= self.ocp.rho:
                best, k_best, best_obj = rk, k_prev, rk.objective
                heap = []
                for a, b in ((1, k_prev - 1), (k_prev + 1, n + 1)):
                    if a <= b:
                        heap.append((-math.inf, counter, a, b))
                        counter += 1
        # Warm-started from the previous step's shifted solution: the root relaxation and every range
        # that contains the previous crossing one stage earlier (where that solution is near-optimal;
        # measured with `bench branching`: closed-loop mean / p95 IPM iterations 88 / 270 -> 78 / 228
        # vs the root only). Starting a child from its parent's solution costs more than cold.
        while heap:
            lb, key, lo, hi = heapq.heappop(heap)
            if lb >= best_obj - self._tol(best_obj):
                continue
            parent = parents.pop(key, None)
            if parent is not None and self._still_optimal(*parent, lo, hi):
                r = parent[0]
            else:
                # with an incumbent the solve stops once a dual bound proves the range worse
                ws = warm if (key == 0 or (k_prev is not None and lo <= k_prev <= hi)) else None
                if key == 0 and root_cold:
                    ws = None
                # a cold solve starts from the incumbent's controls (measured, IPM iterations per
                # plan: default cold mean 20.7 -> 18.4, max 443 -> 141; overspeed cold p95 80 -> 69)
                r = solve(lo, hi, ws, best_obj - self._tol(best_obj),
                          best.U if ws is None and best is not None else None)
                if r.cut_off:
                    continue
            if r.ok and r.penalty < self.ocp.rho:
                # Solved only with a reduced exact penalty (rare: a start far beyond a bound). Its
                # objective is on another scale: a valid lower bound at rho, not comparable; the same
                # plan evaluated at rho is feasible for P(K) when lo == hi.
                if r.objective >= best_obj - self._tol(best_obj):
                    continue
                if lo == hi:
                    if r.objective_full < best_obj:
                        best = dataclasses.replace(r, objective=r.objective_full)
                        k_best, best_obj = lo, r.objective_full
                    open_bounds.append(r.objective)
                    continue
                mid = (lo + hi) // 2
                for a, b in ((lo, mid), (mid + 1, hi)):
                    heapq.heappush(heap, (max(lb, r.objective), counter, a, b))
                    counter += 1
                continue
            if not r.ok:
                if lo == hi:
                    continue  # this K could not be solved; others may
                # cannot bound the range: split it blindly so every K still gets examined
                mid = (lo + hi) // 2
                for a, b in ((lo, mid), (mid + 1, hi)):
                    heapq.heappush(heap, (lb, counter, a, b))
                    counter += 1
                continue
            if r.objective >= best_obj - self._tol(best_obj):
                continue
            if lo == hi:
                best, k_best, best_obj = r, lo, r.objective
                continue
            k, extra, sums = self._feasible_k(lim, r.X, lo, hi)
            if extra <= 1e-9:
                best, k_best, best_obj = r, k, r.objective  # relaxation attained: optimal for the range
                continue
            if best is None:
                # seed an incumbent: in a receding-horizon loop the previous plan's crossing, one
                # stage earlier, warm-started from the shifted previous solution (few iterations, and
                # usually the optimum, so the ranges below prune early); otherwise the relaxed
                # solution's crossing, cold
                k_seed, ws_seed = k, None
                if k_prev is not None:
                    k_seed, ws_seed = int(min(max(k_prev, lo), hi)), warm
                rk = solve(k_seed, k_seed, ws_seed)
                if rk.ok and rk.penalty >= self.ocp.rho and rk.objective < best_obj:
                    best, k_best, best_obj = rk, k_seed, rk.objective
            viol = _range_violation(sums, lo, hi)
            if lo <= k_best <= hi:
                # the incumbent's crossing is solved exactly: split around it (measured, IPM iterations
                # per plan: closed loop `bench branching` mean / p95 36.2 / 97 -> 23.7 / 48)
                kids = [(a, b) for a, b in ((lo, k_best - 1), (k_best + 1, hi)) if a <= b]
            else:
                split = self._split(k, lo, hi)
                kids = [(lo, split), (split + 1, hi)]
            for a, b in kids:
                heapq.heappush(heap, (r.objective, counter, a, b))
                parents[counter] = (r, viol, sums)
                counter += 1
        # proven only if no crossing stage solved at a reduced penalty could still be better
        exact = all(b >= best_obj - self._tol(best_obj) for b in open_bounds)
        return best, k_best, n_solves, iters, exact

    def _previous_step(self, warm: bool) -> tuple[Optional[int], bool]:
        """(the previous plan's crossing one stage earlier, whether that plan violated hard rows);
        (None, False) outside a receding-horizon loop (no usable warm start).

        A previous plan that had to violate hard rows (a start above the speed limit) is a poor
        start for the root relaxation, whose speed rows are relaxed: the root is then solved cold,
        or skipped when there is a previous crossing (measured, overspeed warm steps: IPM
        iterations p95 73 -> 63 for the cold root, 45 -> 28 for the skip)."""
        if not warm or self._prev is None:
            return None, False
        kp = self._prev[1]
        k_prev = (max(kp - 1, 1) if kp <= self.config.horizon else self.config.horizon + 1) if kp > 0 else None
        return k_prev, self._prev[0].max_sigma > 1e-3

    def _solve_native(self, problem: PlanningProblem, lead: Optional[np.ndarray], guess: Optional[Plan] = None,
                      deadline: float = 0.0):
        """``_solve`` (global mode) in C, ``plx_bnb``: the same solves in the same order, without
        ~60 us of Python per convex solve (``deadline`` as there: C gets the time left)."""
        lim4 = self._limits(problem)
        v1, v2, sc, kind = lim4
        vmax = self.config.v_max
        lim = (min(vmax, v1), min(vmax, max(v1, v2)), min(vmax, v2), 0.0 if kind == "none" else sc, _KIND[kind])
        prev = self._warm_source(problem) if self.warm_start else None
        gu = None
        if prev is None and guess is not None:
            gu = guess.controls
            k_prev, root_cold = self._guess_crossing(lim4, guess), True
            self._start = "guess"
        else:
            k_prev, root_cold = self._previous_step(prev is not None)
            self._start = "cold" if prev is None else "shifted"
        opt = self.ocp.bnb_opt
        # the time left, at least 1 ns: 0 means no limit in C
        opt[3] = max(deadline - time.perf_counter(), 1e-9) if deadline else 0.0
        opt[4] = self.faults.time_limit_after if deadline else 0
        try:
            rc = self.ocp.branch_and_bound(problem.x0, lead, lim, prev, k_prev or 0, int(root_cold),
                                           self.faults.fail_crossing, self._p_bnb_out, gu)
        finally:
            opt[3] = opt[4] = 0.0
        out = self._bnb_out
        if rc == -2:
            raise _TimeLimit(int(out[3]), int(out[4]))
        if rc != 0:
            raise RuntimeError("branch-and-bound ran out of solution slots")
        if not out[0]:
            return None, -1, int(out[3]), int(out[4]), True
        best = self.ocp.slot_result(int(out[1]), float(out[6]))
        return best, int(out[2]), int(out[3]), int(out[4]), bool(out[5])

    def _guess_crossing(self, lim: tuple, guess: Plan) -> Optional[int]:
        """The crossing stage (1..N+1) of a guessed plan's states; None without a change ahead."""
        if lim[3] == "none":
            return None
        return self._crossing_and_sums(lim, guess.states)[0]

    def _still_optimal(self, r: ConvexResult, viol: float, sums: np.ndarray, lo: int, hi: int) -> bool:
        """Whether the parent's relaxed solution r (speed/position-row violation ``viol`` in its own
        range, which contains [lo, hi]; ``sums`` from ``_crossing_and_sums``) solves R(lo, hi) too.

        R(lo, hi) is the parent's relaxation with tighter speed/position rows; if r violates them no
        more than before, it is feasible at the same objective, hence optimal (measured: about one
        child in four of a range that cannot be pruned, each a cold solve of 10-35 iterations).
        Not for a solution obtained with the reduced exact penalty (another objective scale).
        """
        if r.penalty < self.ocp.rho:
            return False
        return _range_violation(sums, lo, hi) - viol <= 1e-9

    def _split(self, k: int, lo: int, hi: int) -> int:
        """Split [lo, hi] into [lo, split] and [split + 1, hi]."""
        if self.branching == "crossing":
            return min(max(k, lo), hi - 1)
        if self.branching == "bisect":
            return (lo + hi - 1) // 2
        # hybrid: at the relaxed crossing, but each side keeps at least a quarter of the range
        q = max((hi - lo + 1) // 4, 1)
        return min(max(k, lo + q - 1), hi - q)

    def _tol(self, best_obj: float) -> float:
        if not math.isfinite(best_obj):
            return 0.0
        return self.bnb_rel_tol * max(1.0, abs(best_obj))

    def _true_violation(self, problem: PlanningProblem, X: np.ndarray) -> float:
        """Largest violation of the hard rows (box and true speed limit) over stages 1..N."""
        c = self.config
        sl = problem.speed_limit
        if self._lib is not None and X.flags.c_contiguous and X.dtype == np.float64:
            return float(self._lib.plx_true_violation(c.horizon, X.ctypes.data,
                                                      self._p_box_lo, self._p_box_hi, sl.v_max_1, sl.v_max_2,
                                                      sl.s_change if sl.has_change else 0.0, int(sl.has_change),
                                                      _S_TOL))
        Y = X[1:, 1:]                                   # v, a, j of stages 1..N
        if sl.has_change:
            s = X[1:, 0]
            vhi = np.minimum(np.where(s < sl.s_change - _S_TOL, sl.v_max_1, np.where(
                s > sl.s_change + _S_TOL, sl.v_max_2, max(sl.v_max_1, sl.v_max_2))), c.v_max)
        else:
            vhi = min(sl.v_max_1, c.v_max)
        return float(max((self._box_lo - Y).max(), (Y[:, 1:] - self._box_hi_aj).max(), (Y[:, 0] - vhi).max(), 0.0))


class _TimeLimit(Exception):
    """The time limit of a plan passed before the search ended (``solves`` convex solves and
    ``iters`` IPM iterations spent)."""

    def __init__(self, solves: int, iters: int) -> None:
        super().__init__(f"time limit after {solves} convex solves")
        self.solves, self.iters = solves, iters


def _check_time_limit(name: str, value: Any) -> float:
    """``value`` as a float in [0, 10] s; ValueError naming ``name`` otherwise."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
            math.isfinite(value) and 0.0 <= value <= 10.0):
        raise ValueError(f"{name} must be a number in [0, 10] s (0: no limit), got {value!r}")
    return float(value)


def _range_violation(sums: np.ndarray, lo: int, hi: int) -> float:
    """L1 violation of R(lo, hi)'s speed/position rows from ``_crossing_and_sums``: stages < lo before
    the change, lo..hi-1 relaxed, >= hi after."""
    return float(sums[0, lo - 1] + sums[1, hi - 1] - sums[1, lo - 1] + sums[2, -1] - sums[2, hi - 1])


def _status_text(r: ConvexResult) -> str:
    from .convex import STATUS_TEXT

    return STATUS_TEXT.get(r.status, str(r.status))


def _check_options(backend: str, kwargs: dict) -> None:
    """ValueError naming the valid options if ``kwargs`` holds a name MpcPlanner does not take."""
    allowed = [p for p in inspect.signature(MpcPlanner.__init__).parameters if p not in ("self", "cfg")]
    bad = sorted(set(kwargs) - set(allowed))
    if bad:
        raise ValueError(f"{backend} planner: unknown option(s) {bad}; valid options: {sorted(allowed)}")


def make_mpc(cfg: OcpConfig, **kwargs) -> MpcPlanner:
    """Factory registered as ``mpc``."""
    _check_options("mpc", kwargs)
    return MpcPlanner(cfg, **kwargs)


def make_mpc_casadi(cfg: OcpConfig, **kwargs) -> MpcPlanner:
    """Factory registered as ``mpc_casadi`` (IPOPT engine)."""
    kwargs.setdefault("engine", "casadi")
    # IPOPT loses accuracy with a 1e8 L1 weight (measured: 2e-4 m state error); 1e6 is exact unless
    # the safety distance is violated by metres.
    kwargs.setdefault("exact_penalty", 1e6)
    kwargs.setdefault("name", "mpc_casadi")
    _check_options("mpc_casadi", kwargs)
    return MpcPlanner(cfg, **kwargs)
