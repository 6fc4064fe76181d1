"""One convex longitudinal OCP with a fixed speed-limit pattern, and its two solver engines.

The discontinuous speed limit is handled one level up (``mpc.py``, branch-and-bound over the
crossing stage). Here every stage k = 1..N has plain bounds

    bounds[k-1] = [v_hi, v_lo, a_hi, a_lo, j_hi, j_lo, s_hi, s_lo]     (|value| >= 1e19: absent)

softened with an exact L1 penalty ``rho`` (zero whenever the hard rows are satisfiable and rho
exceeds their multipliers), the paper's quadratic slack on the safety distance and on a_N = 0.

Engines:
- ``"ipm"`` (default): the C primal-dual interior-point method with a Riccati recursion
  (``_ipm.c``), about 10-20 us per iteration here.
- ``"casadi"``: the same problem in CasADi, solved by IPOPT (multiple shooting). Slow; used as a
  cross-check and where no C compiler exists.
"""
from __future__ import annotations

import ctypes
import dataclasses
import logging
import math
from typing import Optional

import numpy as np

from ..config import OcpConfig
from ..dynamics import discrete_matrices
from ._native import META as _META
from ._native import N_EXTRA, N_ROWS, PlxCtx

log = logging.getLogger(__name__)

ABSENT = 1e20          # marks a bound row as absent (anything >= 1e19)
STATUS_TEXT = {0: "converged", 1: "iteration limit", 2: "numerical failure",
               3: "converged to 1e-6 (numerical limit)", 4: "cut off (optimum proven above the cutoff)"}
CUT_OFF = 4            # status: stopped early, ``objective`` is a dual lower bound above the cutoff


@dataclasses.dataclass
class ConvexResult:
    """Solution of one convex OCP. ``X`` (N+1, 4), ``U`` (N,); ``objective`` includes penalties."""

    status: int
    X: np.ndarray
    U: np.ndarray
    objective: float
    iterations: int
    stationarity: float
    primal_residual: float
    max_zeta: float      # largest safety-distance slack [m]
    max_sigma: float     # largest exact-penalty slack (hard-row violation)
    warm: Optional[tuple] = None  # (U, E, T, L) for warm-starting a related solve
    penalty: float = 0.0          # exact-penalty weight the solution was obtained with
    # the same plan's objective at the configured penalty (differs when ``penalty`` was reduced):
    # then ``objective`` is a lower bound on the optimum at the configured penalty, this an upper one
    objective_full: float = math.nan
    warm_flat: Optional[np.ndarray] = None   # ``warm``'s arrays, contiguous (they are views of it)

    @property
    def ok(self) -> bool:
        return self.status in (0, 3)

    @property
    def cut_off(self) -> bool:
        """Stopped early: the optimum is proven above the requested cutoff (``objective`` is the bound)."""
        return self.status == CUT_OFF


def _result(meta: np.ndarray, X: np.ndarray, flat: np.ndarray, n: int, objective: float) -> ConvexResult:
    """A ConvexResult from the C solver's meta (``META`` in _ipm.c), states X (N+1, 4) and the
    iterate ``flat`` (U | E | T | L, not shared); a cut-off solve is only a bound: no warm start."""
    st, _, obj_full, pen, iters, stat, prim, mz, ms = meta[:9].tolist()
    warm = _split_uetl(flat, n)
    cut = st == CUT_OFF
    return ConvexResult(status=int(st), X=X, U=warm[0], objective=objective, objective_full=obj_full,
                        iterations=int(iters), stationarity=stat, primal_residual=prim, max_zeta=mz,
                        max_sigma=ms, warm=None if cut else warm, penalty=pen, warm_flat=None if cut else flat)


def _split_uetl(flat: np.ndarray, n: int) -> tuple:
    """Views U (N), E (N * N_EXTRA), T, L (N * N_ROWS each) of one contiguous iterate."""
    a, b, c = n, n * (1 + N_EXTRA), n * (1 + N_EXTRA + N_ROWS)
    return flat[:a], flat[a:b], flat[b:c], flat[c:]


@dataclasses.dataclass(frozen=True)
class SolveFaults:
    """Fault injection (the documented seam for tests; production uses the default, no fault):
    ``fail_crossing`` = K > 0 makes every solve of the crossing subproblem P(K) fail at the configured
    exact penalty, as a start far beyond a bound sometimes does, so the solver takes its real
    reduced-penalty path; ``time_limit_after`` = k > 0 makes a plan with a time limit find it passed
    once k convex solves have started (a search cut short at a known point, independent of the
    machine's speed). Passed to ``MpcPlanner(faults=...)`` (``make_planner("mpc", faults=...)``)."""

    fail_crossing: int = 0
    time_limit_after: int = 0

    def __post_init__(self) -> None:
        for name in ("fail_crossing", "time_limit_after"):
            k = getattr(self, name)
            if isinstance(k, bool) or not isinstance(k, int) or k < 0:
                raise ValueError(f"SolveFaults.{name} must be an int >= 0 (0 = no fault), got {k!r}")


class ConvexOcp:
    """Builds everything that does not change between solves once (matrices, weights, buffers)."""

    def __init__(self, cfg: OcpConfig, engine: str = "ipm", exact_penalty: float = 1e8,
                 tol: float = 1e-8, max_iter: int = 200, mu0: float = 1.0, lam_dist0: float = 0.0) -> None:
        if engine not in ("ipm", "casadi"):
            raise ValueError(f"engine must be one of 'ipm', 'casadi', got {engine!r}")
        if not exact_penalty > 0:
            raise ValueError(f"exact_penalty must be > 0, got {exact_penalty}")
        self.cfg = cfg
        self.engine = engine
        self.rho = float(exact_penalty)
        self.tol = float(tol)
        self.max_iter = int(max_iter)
        n = cfg.horizon
        self.n = n
        self.A, self.B = discrete_matrices(cfg.t_d)
        disc = cfg.gamma ** np.arange(n + 1)
        self.wa = np.ascontiguousarray(cfg.w_a * disc)
        self.wj = np.ascontiguousarray(cfg.w_j * disc)
        self.ws = np.ascontiguousarray(cfg.w_s * disc)
        self.wu = np.ascontiguousarray(cfg.w_u * disc[:n])
        self.scal = np.array([cfg.w_slack_dist, cfg.w_slack_a_terminal, self.rho, cfg.d_min,
                              cfg.t_brake, cfg.a_brake, self.tol, mu0, lam_dist0, 0.0, math.inf])
        if engine == "ipm":
            self._init_ipm()
        else:
            self._init_casadi()

    # ------------------------------------------------------------------ bounds helpers
    @property
    def bounds_buffer(self) -> np.ndarray:
        """(N, 8) bounds buffer of the ipm engine: fill it and pass it as ``bounds`` to skip a copy."""
        return self._bnd

    def base_bounds(self) -> np.ndarray:
        """(N, 8) bounds with the box constraints and no speed limit or position rows."""
        c = self.cfg
        b = np.empty((self.n, 8))
        b[:] = [c.v_max, c.v_min, c.a_max, c.a_min, c.j_max, c.j_min, ABSENT, -ABSENT]
        return b

    # ------------------------------------------------------------------ ipm engine
    def _init_ipm(self) -> None:
        from . import _native

        self._lib = _native.load()
        n = self.n
        self._Am = np.ascontiguousarray(self.A, dtype=np.float64).reshape(16).copy()
        self._Bv = np.ascontiguousarray(self.B, dtype=np.float64).copy()
        self._x0 = np.zeros(4)
        self._bnd = np.zeros((n, 8))
        self._lead = np.zeros((n, 2))
        # the iterate U | E | T | L, contiguous (a warm start is one copy; plx_bnb reads it there)
        self._uetl = np.zeros(n * (1 + N_EXTRA + 2 * N_ROWS))
        self._U, self._E, self._T, self._L = _split_uetl(self._uetl, n)
        self._X = np.zeros((n + 1, 4))
        self._meta = np.zeros(_META)
        self._work = np.zeros(int(self._lib.plx_work_size(n)))
        self._act = np.zeros(n * N_ROWS, dtype=np.uint8)
        self._base = self.base_bounds()
        self.lim = np.zeros(5)     # plx_bnb: v before, v relaxed, v after, s_change, kind
        # plx_bnb: relative pruning tolerance, branching rule, s tolerance, time limit, fault injection
        self.bnb_opt = np.zeros(5)
        self._pool: Optional[np.ndarray] = None   # plx_bnb's slots, allocated on first use (~2 MB)
        # the solver context (plx_ctx in _ipm.h): the buffers' addresses (they live as long as self), so
        # a call passes one pointer instead of ~20 arrays (ctypes converts each argument, ~0.3 us)
        ptr = lambda a: a.ctypes.data  # noqa: E731
        self._ctx = PlxCtx(A=ptr(self._Am), B=ptr(self._Bv), x0=ptr(self._x0), wa=ptr(self.wa), wj=ptr(self.wj),
                           wu=ptr(self.wu), ws=ptr(self.ws), scal=ptr(self.scal), bnd=ptr(self._bnd),
                           lead=ptr(self._lead), U=ptr(self._U), E=ptr(self._E), T=ptr(self._T), L=ptr(self._L),
                           X=ptr(self._X), work=ptr(self._work), act=ptr(self._act), base=ptr(self._base),
                           lim=ptr(self.lim), opt=ptr(self.bnb_opt), pool=None)
        self._p_ctx, self._p_meta = ctypes.addressof(self._ctx), ptr(self._meta)

    def pool(self) -> np.ndarray:
        """plx_bnb's solution slots (allocated once, on first use)."""
        if self._pool is None:
            self._pool = np.zeros(int(self._lib.plx_pool_size(self.n)))
            self._ctx.pool = self._pool.ctypes.data
        return self._pool

    def solve(self, x0: np.ndarray, bounds: np.ndarray, lead: Optional[np.ndarray],
              warm: Optional[tuple] = None, cutoff: float = math.inf, primal: Optional[np.ndarray] = None,
              fail: bool = False) -> ConvexResult:
        """Solve for x0 (4,), bounds (N, 8) and lead (N, 2) [s, v] of stages 1..N (or None).

        ``cutoff``: the IPM may stop as soon as a Lagrangian dual bound proves the optimum to be
        above it (status ``CUT_OFF``, ``objective`` = that bound); a branch-and-bound passes its
        incumbent. ``primal`` (N,): without ``warm``, start from these controls (slacks and
        multipliers cold). Only the ``ipm`` engine uses these two. A failed solve is retried in C (cold, then
        with a safer step, then with the exact penalty reduced: ``penalty`` says which; iterations
        count every attempt). ``fail``: fault injection (every attempt at the configured penalty
        fails; see :class:`SolveFaults`).
        """
        if self.engine == "casadi":
            return self._solve_casadi(x0, bounds, lead)
        self._x0[:] = x0
        if bounds is not self._bnd:   # a caller may fill ``bounds_buffer`` in place
            self._bnd[:] = bounds
        has_lead = lead is not None
        if has_lead:
            self._lead[:] = lead
        start = 0
        if warm is not None:
            self.set_warm(warm)
            start = 1
        elif primal is not None:
            self._U[:] = primal
            start = 2
        self._lib.plx_convex(self._p_ctx, self.n, self.max_iter, int(has_lead), start, cutoff,
                             int(fail), self._p_meta)
        return _result(self._meta, self._X.copy(), self._uetl.copy(), self.n, float(self._meta[1]))

    def set_warm(self, warm: tuple, flat: Optional[np.ndarray] = None) -> None:
        """Load a warm start (U, E, T, L) into the solver's iterate (``flat``: the same, contiguous)."""
        if flat is not None:
            self._uetl[:] = flat
        else:
            self._U[:], self._E[:], self._T[:], self._L[:] = warm

    def branch_and_bound(self, x0: np.ndarray, lead: Optional[np.ndarray], lim: tuple, prev: Optional[ConvexResult],
                         k_prev: int, root_cold: int, fail_k: int, out: int,
                         guess: Optional[np.ndarray] = None) -> int:
        """Run ``plx_bnb`` (MpcPlanner's branch-and-bound in C) for x0 (4,) and lead (N, 2) or None.

        ``lim`` = (v before, v relaxed, v after, s_change, kind code); ``prev``: the previous MPC
        step's solution (warm start, shifted in C) or None; ``k_prev``: its crossing one stage
        earlier (0: none); ``guess`` (N,): without ``prev``, controls of a guessed plan (a learned
        one) that the warm solves start from instead (not shifted; ``k_prev`` is then the guess's
        crossing stage); ``out``: address of 9 doubles (see ``plx_bnb``). The caller sets
        ``bnb_opt`` and calls ``pool()`` once first. Returns plx_bnb's code; the solution is then
        ``slot_result(out[1], ...)``.
        """
        self._x0[:] = x0
        if lead is not None:
            self._lead[:] = lead
        self.lim[:] = lim
        warm = 0
        if prev is not None:
            assert prev.warm is not None   # a warm source is a converged solve, never a cut-off one
            self.set_warm(prev.warm, prev.warm_flat)
            warm = 1
        elif guess is not None:
            self._U[:] = guess
            warm = 2
        return self._lib.plx_bnb(self._p_ctx, self.n, self.max_iter, int(lead is not None), warm,
                                 k_prev, root_cold, fail_k, out)

    def slot_result(self, slot: int, objective: float) -> ConvexResult:
        """The solution in plx_bnb's slot ``slot`` (copied out of the pool), reported with ``objective``."""
        n = self.n
        nw = n * (1 + N_EXTRA + 2 * N_ROWS)
        sl = _META + nw + 7 * (n + 1)   # slot_len() in _ipm.c
        off = nw + slot * sl
        seg = self.pool()[off:off + sl].copy()
        X = seg[_META + nw:_META + nw + 4 * (n + 1)].reshape(n + 1, 4)
        return _result(seg[:_META], X, seg[_META:_META + nw], n, objective)

    # ------------------------------------------------------------------ casadi engine
    def _init_casadi(self) -> None:
        import casadi as ca

        from ..dynamics import casadi_step

        c, n = self.cfg, self.n
        f = casadi_step(c.t_d)
        X = ca.SX.sym("X", 4, n + 1)
        U = ca.SX.sym("U", n)
        Z = ca.SX.sym("Z", n)            # distance slack
        ZA = ca.SX.sym("ZA")             # terminal-acceleration slack
        S = ca.SX.sym("S", 8, n)         # L1 slacks
        x0 = ca.SX.sym("x0", 4)
        Pb = ca.SX.sym("Pb", 8, n)       # bounds (absent rows get a huge value: harmless)
        Pl = ca.SX.sym("Pl", 2, n)       # lead s, v
        use_lead = ca.SX.sym("use_lead")
        comp = [1, 1, 2, 2, 3, 3, 0, 0]
        sg = [1, -1, 1, -1, 1, -1, 1, -1]
        obj = 0
        g = [X[:, 0] - x0]
        lbg = [0.0] * 4
        ubg = [0.0] * 4
        for k in range(n):
            obj += self.wa[k] * X[2, k] ** 2 + self.wj[k] * X[3, k] ** 2 + self.wu[k] * U[k] ** 2 - self.ws[k] * X[0, k]
            g.append(X[:, k + 1] - f(X[:, k], U[k]))
            lbg += [0.0] * 4
            ubg += [0.0] * 4
        obj += self.wa[n] * X[2, n] ** 2 + self.wj[n] * X[3, n] ** 2 - self.ws[n] * X[0, n]
        for k in range(1, n + 1):
            for m in range(8):
                g.append(sg[m] * (X[comp[m], k] - Pb[m, k - 1]) - S[m, k - 1])
                lbg.append(-ca.inf)
                ubg.append(0.0)
                obj += self.rho * S[m, k - 1]
            s, v = X[0, k], X[1, k]
            sl, vl = Pl[0, k - 1], Pl[1, k - 1]
            q = (v ** 2 - vl ** 2) / (2 * c.a_brake) + v * c.t_brake
            g.append(use_lead * (q + s - sl) - Z[k - 1])
            g.append(use_lead * (c.d_min + s - sl) - Z[k - 1])
            lbg += [-ca.inf, -ca.inf]
            ubg += [0.0, 0.0]
            obj += c.w_slack_dist * Z[k - 1] ** 2
        g.append(X[2, n] - ZA)
        g.append(-X[2, n] - ZA)
        lbg += [-ca.inf, -ca.inf]
        ubg += [0.0, 0.0]
        obj += c.w_slack_a_terminal * ZA ** 2
        w = ca.vertcat(ca.vec(X), U, Z, ZA, ca.vec(S))
        p = ca.vertcat(x0, ca.vec(Pb), ca.vec(Pl), use_lead)
        nlp = {"x": w, "f": obj, "g": ca.vertcat(*g), "p": p}
        opts = {"ipopt.print_level": 0, "print_time": 0, "ipopt.tol": 1e-10,
                "ipopt.constr_viol_tol": 1e-10, "ipopt.max_iter": 500, "ipopt.sb": "yes"}
        self._solver = ca.nlpsol("ocp", "ipopt", nlp, opts)
        nw = w.shape[0]
        lbw = -np.inf * np.ones(nw)
        lbw[4 * (n + 1) + n:4 * (n + 1) + n + n + 1] = 0.0          # Z, ZA >= 0
        lbw[4 * (n + 1) + 2 * n + 1:] = 0.0                          # S >= 0
        self._lbw, self._ubw = lbw, np.inf * np.ones(nw)
        self._lbg, self._ubg = np.array(lbg, dtype=float), np.array(ubg, dtype=float)
        self._nw = nw

    def _solve_casadi(self, x0: np.ndarray, bounds: np.ndarray, lead: Optional[np.ndarray]) -> ConvexResult:
        n = self.n
        b = np.where(np.abs(bounds) >= 1e19, np.sign(bounds) * 1e6, bounds)  # absent rows: never active
        pl = np.zeros((2, n)) if lead is None else np.asarray(lead).T
        p = np.concatenate([x0, b.T.reshape(-1, order="F"), pl.reshape(-1, order="F"),
                            [0.0 if lead is None else 1.0]])
        sol = self._solver(x0=np.zeros(self._nw), p=p, lbx=self._lbw, ubx=self._ubw, lbg=self._lbg, ubg=self._ubg)
        stats = self._solver.stats()
        w = np.array(sol["x"]).reshape(-1)
        X = w[:4 * (n + 1)].reshape(n + 1, 4)
        U = w[4 * (n + 1):4 * (n + 1) + n]
        Z = w[4 * (n + 1) + n:4 * (n + 1) + 2 * n]
        S = w[4 * (n + 1) + 2 * n + 1:]
        ok = bool(stats.get("success", False))
        return ConvexResult(status=0 if ok else 2, X=X, U=U, objective=float(sol["f"]), penalty=self.rho,
                            objective_full=float(sol["f"]),
                            iterations=int(stats.get("iter_count", 0)), stationarity=float("nan"),
                            primal_residual=float("nan"),
                            max_zeta=float(Z.max(initial=0.0) if lead is not None else 0.0),
                            max_sigma=float(S.max(initial=0.0)))
