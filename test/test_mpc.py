"""The MPC backend solves real OCPs: optimality against an independent formulation, warm start,
properties over random inputs, bad input, unavoidable collisions and solver failures."""
from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
import scipy.linalg
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from plannetx_ros.core import dynamics
from plannetx_ros.core.config import OcpConfig
from plannetx_ros.core.planners import available_planners, make_planner
from plannetx_ros.core.planners.convex import SolveFaults
from plannetx_ros.core.prediction import predict_lead
from plannetx_ros.core.sampling import next_step_problem, sample_problem
from plannetx_ros.core.types import PlanningProblem

CFG = OcpConfig()


@pytest.fixture(scope="module")
def mpc():
    return make_planner("mpc", CFG, warm_start=False)


def reference_global(cfg: OcpConfig, p: PlanningProblem):
    """Independent formulation: Opti + IPOPT, hard boxes, the speed limit by enumerating the
    crossing stage K with *both* position rows (s < s_change before K, s >= s_change from K)."""
    n = cfg.horizon
    a_c = np.zeros((5, 5))
    for i in range(4):
        a_c[i, i + 1] = 1.0
    e = scipy.linalg.expm(a_c * cfg.t_d)
    A, B = e[:4, :4], e[:4, 4]
    sl = p.speed_limit
    ks = range(1, n + 2) if sl.has_change and p.x0[0] < sl.s_change else [None]
    best = (math.inf, None)
    for K in ks:
        o = ca.Opti()
        X, U = o.variable(4, n + 1), o.variable(n)
        Z, ZA = o.variable(n), o.variable()
        o.subject_to(X[:, 0] == p.x0)
        J = 0
        for k in range(n + 1):
            g = cfg.gamma ** k
            J += g * (cfg.w_a * X[2, k] ** 2 + cfg.w_j * X[3, k] ** 2 - cfg.w_s * X[0, k])
            if k < n:
                J += g * cfg.w_u * U[k] ** 2
                o.subject_to(X[:, k + 1] == ca.mtimes(ca.DM(A), X[:, k]) + ca.DM(B) * U[k])
        for k in range(1, n + 1):
            s, v, a, j = X[0, k], X[1, k], X[2, k], X[3, k]
            o.subject_to(o.bounded(cfg.v_min, v, cfg.v_max))
            o.subject_to(o.bounded(cfg.a_min, a, cfg.a_max))
            o.subject_to(o.bounded(cfg.j_min, j, cfg.j_max))
            if K is None:
                vlim = sl.v_max_2 if (sl.has_change and p.x0[0] >= sl.s_change) else sl.v_max_1
                o.subject_to(v <= vlim)
            elif k < K:
                o.subject_to(v <= sl.v_max_1)
                o.subject_to(s <= sl.s_change)
            else:
                o.subject_to(v <= sl.v_max_2)
                o.subject_to(s >= sl.s_change)
            if p.lead is not None:
                sl_k, vl_k = p.lead[k, 0], p.lead[k, 1]
                safe = (v ** 2 - vl_k ** 2) / (2 * cfg.a_brake) + v * cfg.t_brake
                o.subject_to(safe - (sl_k - s) <= Z[k - 1])
                o.subject_to(cfg.d_min - (sl_k - s) <= Z[k - 1])
            J += cfg.w_slack_dist * Z[k - 1] ** 2
        o.subject_to(Z >= 0)
        o.subject_to(o.bounded(-ZA, X[2, n], ZA))
        J += cfg.w_slack_a_terminal * ZA ** 2
        o.minimize(J)
        o.solver("ipopt", {"print_time": 0}, {"print_level": 0, "tol": 1e-11, "constr_viol_tol": 1e-11,
                                              "sb": "yes", "max_iter": 3000})
        try:
            sol = o.solve()
        except RuntimeError:
            continue  # this crossing stage is infeasible
        if sol.value(J) < best[0]:
            best = (sol.value(J), np.array(sol.value(X)).T)
    return best


def _hard_feasible_instances(n_change: int, n_plain: int, seed: int):
    rng = np.random.default_rng(seed)
    planner = make_planner("mpc", CFG, warm_start=False)
    out = {True: [], False: []}
    while len(out[True]) < n_change or len(out[False]) < n_plain:
        p, info = sample_problem(rng, CFG, p_change=0.6)
        plan = planner.plan(p)
        if plan.status.success and plan.status.max_violation < 1e-7 and plan.status.max_slack < 1e-3:
            bucket = out[info.has_change]
            if len(bucket) < (n_change if info.has_change else n_plain):
                bucket.append(p)
    return out[True] + out[False]


@pytest.mark.slow   # the independent reference: Opti + IPOPT over every crossing stage
@pytest.mark.parametrize("p", _hard_feasible_instances(6, 3, seed=7))
def test_mpc_matches_independent_global_optimum(mpc, p):
    plan = mpc.plan(p)
    ref_obj, ref_x = reference_global(CFG, p)
    assert plan.status.globally_optimal and plan.status.success
    assert abs(plan.status.objective - ref_obj) <= 1e-6 * max(1.0, abs(ref_obj))
    np.testing.assert_allclose(plan.states, ref_x, atol=1e-4, rtol=0)


def test_speed_limit_drop_is_respected_at_the_position(mpc):
    p = PlanningProblem(x0=np.array([0.0, 30.0, 0.0, 0.0]), lead=None, speed_limit=(33.0, 20.0, 80.0))
    plan = mpc.plan(p)
    s, v = plan.states[1:, 0], plan.states[1:, 1]
    assert np.all(v[s >= 80.0 + 1e-6] <= 20.0 + 1e-6)
    assert plan.states[-1, 0] > 80.0          # it does pass the sign
    assert abs(plan.states[-1, 2]) < 0.05     # a_N -> 0


def _receding_steps(planner, rng: np.random.Generator, n: int, **sample_kw):
    """n crash-free random instances: yields the next MPC step q after ``planner`` planned the first
    one (so the planner holds the warm start for q)."""
    done = 0
    while done < n:
        p, _ = sample_problem(rng, CFG, **sample_kw)
        planner.reset()
        first = planner.plan(p)
        if first.status.max_slack > 1e-3:
            continue
        done += 1
        yield next_step_problem(p, first.states, CFG.t_d)


def test_warm_start_same_optimum_fewer_iterations():
    rng = np.random.default_rng(11)
    warm_pl = make_planner("mpc", CFG)
    cold_pl = make_planner("mpc", CFG, warm_start=False)
    it_w = it_c = 0
    for q in _receding_steps(warm_pl, rng, 12):
        w, c = warm_pl.plan(q), cold_pl.plan(q)
        np.testing.assert_allclose(w.states, c.states, atol=1e-4)
        assert abs(w.status.objective - c.status.objective) <= 1e-6 * max(1.0, abs(c.status.objective))
        it_w += w.status.iterations
        it_c += c.status.iterations
    assert it_w < it_c


valid_state = st.tuples(st.floats(-100, 100), st.floats(0, 45), st.floats(-8, 5), st.floats(-10, 10))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(x0=valid_state, gap=st.floats(-5, 200), vl=st.floats(0, 45), al=st.floats(-6, 4),
       v1=st.floats(1, 45), v2=st.floats(1, 45), sc=st.floats(-50, 250), has_lead=st.booleans())
def test_properties_over_random_valid_inputs(mpc, x0, gap, vl, al, v1, v2, sc, has_lead):
    x0 = np.array(x0)
    lead = predict_lead(x0[0] + gap, vl, al, CFG.horizon, CFG.t_d, CFG.t_acc) if has_lead else None
    plan = mpc.plan(PlanningProblem(x0=x0, lead=lead, speed_limit=(v1, v2, sc)))
    assert np.all(np.isfinite(plan.states)) and np.all(np.isfinite(plan.controls))
    np.testing.assert_array_equal(plan.states[0], x0)
    np.testing.assert_allclose(dynamics.rollout(x0, plan.controls, CFG.t_d), plan.states, rtol=1e-9, atol=1e-7)
    st_ = plan.status
    if not st_.fallback_used:
        v, a, j = plan.states[1:, 1], plan.states[1:, 2], plan.states[1:, 3]
        box = max((v - CFG.v_max).max(), (CFG.v_min - v).max(), (a - CFG.a_max).max(), (CFG.a_min - a).max(),
                  (j - CFG.j_max).max(), (CFG.j_min - j).max(), 0.0)
        assert box <= st_.max_violation + 1e-6           # the status tells the truth
        if st_.success:
            assert box <= 1e-4 and st_.max_slack <= 1e-3
    else:
        assert not st_.success and "braking" in st_.message


def test_wrong_lead_length_names_the_field(mpc):
    p = PlanningProblem(x0=np.array([0.0, 10.0, 0.0, 0.0]), lead=predict_lead(30, 10, 0, 20, 0.2, 1.0))
    with pytest.raises(ValueError, match="lead"):
        mpc.plan(p)


def test_unavoidable_collision_gives_least_violating_plan(mpc):
    lead = predict_lead(3.0, 0.0, 0.0, CFG.horizon, CFG.t_d, CFG.t_acc)   # stopped car 3 m ahead
    plan = mpc.plan(PlanningProblem(x0=np.array([0.0, 25.0, 0.0, 0.0]), lead=lead, speed_limit=(30, 30, math.inf)))
    assert not plan.status.success and not plan.status.fallback_used
    assert plan.status.max_slack > 1.0 and "safety distance" in plan.status.message
    assert np.all(np.isfinite(plan.states))
    # it brakes as hard as the jerk bound allows (a_3 = -2.0 from a_0 = 0 with j >= -4), and the hard
    # rows stay hard: the quadratic distance slack is never traded for a jerk or speed violation
    assert plan.states[3, 2] <= -2.0 + 1e-6
    assert plan.states[1:, 3].min() >= CFG.j_min - 1e-6 and plan.states[1:, 1].min() >= CFG.v_min - 1e-6
    assert plan.status.max_violation <= 1e-6


def test_solver_failure_returns_safe_braking_plan():
    broken = make_planner("mpc", CFG, max_iter=1, warm_start=False)
    lead = predict_lead(60.0, 15.0, 0.0, CFG.horizon, CFG.t_d, CFG.t_acc)
    plan = broken.plan(PlanningProblem(x0=np.array([0.0, 25.0, 0.5, 0.0]), lead=lead))
    assert plan.status.fallback_used and not plan.status.success
    assert "iteration limit" in plan.status.message
    assert plan.states[-1, 1] < 25.0 and np.all(plan.states[:, 1] > -0.05)
    assert np.all(np.isfinite(plan.states))


@pytest.mark.slow   # IPOPT solves
def test_casadi_engine_agrees_with_ipm(mpc):
    ref = make_planner("mpc_casadi", CFG, warm_start=False)
    for p in _hard_feasible_instances(1, 1, seed=3):
        a, b = mpc.plan(p), ref.plan(p)
        np.testing.assert_allclose(a.states, b.states, atol=1e-4)


def test_registry_lists_and_rejects():
    assert "mpc" in available_planners()
    with pytest.raises(ValueError, match="valid planners"):
        make_planner("nope", CFG)


def test_local_mode_says_it_is_not_proven(mpc):
    local = make_planner("mpc", CFG, mode="local", warm_start=False)
    p = PlanningProblem(x0=np.array([0.0, 30.0, 0.0, 0.0]), lead=None, speed_limit=(33.0, 20.0, 80.0))
    a, b = local.plan(p), mpc.plan(p)
    assert a.status.solver_status == "local" and not a.status.globally_optimal
    assert "not proven" in a.status.message
    assert a.status.objective >= b.status.objective - 1e-6 * abs(b.status.objective)
    with pytest.raises(ValueError, match="mode"):
        make_planner("mpc", CFG, mode="fast")


@pytest.mark.parametrize("branching", ["bisect", "crossing"])
def test_branching_rules_reach_the_same_optimum(mpc, branching):
    other = make_planner("mpc", CFG, warm_start=False, branching=branching)
    rng = np.random.default_rng(21)
    n = 0
    while n < 15:
        p, info = sample_problem(rng, CFG, p_change=1.0)
        a, b = mpc.plan(p), other.plan(p)
        if a.status.solver_status != "optimal" or b.status.solver_status != "optimal":
            continue  # a reduced exact penalty changes the objective's scale
        n += 1
        assert abs(a.status.objective - b.status.objective) <= 1e-7 * max(1.0, abs(a.status.objective))


@pytest.mark.slow   # a fresh process planning with IPOPT
def test_without_a_compiler_the_mpc_falls_back_to_casadi(tmp_path):
    """A fresh process on a source tree without built libraries (a copy of the package), an empty cache
    ($PLANNETX_CACHE_DIR) and no compiler ($CC names none)."""
    import os
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    for name in ("plannetx_ros", "msg_adapters"):
        shutil.copytree(root / name, tmp_path / "src" / name, ignore=shutil.ignore_patterns("*.so", "__pycache__"))

    code = ("import math, numpy as np; from plannetx_ros.core.planners import make_planner; "
            "from plannetx_ros.core.types import PlanningProblem; p = make_planner('mpc', warm_start=False); "
            "plan = p.plan(PlanningProblem(x0=np.array([0.0, 20.0, 0.0, 0.0]), lead=None, "
            "speed_limit=(25.0, 25.0, math.inf))); "
            "print(p.engine, plan.status.success, bool(np.all(np.isfinite(plan.states))))")
    env = dict(os.environ, PLANNETX_CACHE_DIR=str(tmp_path / "cache"), CC=str(tmp_path / "no-such-compiler"),
               PYTHONPATH=str(tmp_path / "src"))
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, env=env,
                       cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["casadi", "True", "True"], r.stdout + r.stderr


def _enumerated_optimum(planner, p: PlanningProblem):
    """Best objective over every crossing stage K, each P(K) solved exactly (no branch-and-bound);
    None when some P(K) needed the reduced exact penalty (its objective is on another scale)."""
    res = [planner.solve_crossing(p, k) for k in planner.crossing_stages(p)]
    if any(r.penalty < planner.ocp.rho for r in res):
        return None
    return min(r.objective for r in res if r.ok)


@pytest.mark.parametrize("bnb", ["native", "python"])
def test_receding_horizon_branch_and_bound_shortcuts_keep_the_global_optimum(monkeypatch, bnb):
    """Warm steps seed the incumbent at the previous crossing and reuse parents' relaxed solutions;
    both shortcuts run here (counted by the C implementation, or by wrapping the Python one), and
    every warm plan equals the optimum over all crossing stages."""
    pl = make_planner("mpc", CFG, bnb=bnb)
    assert pl.bnb == bnb
    calls = {"reused": 0, "seeded": 0, "warm_solves": 0}
    if bnb == "python":
        still, solve = pl._still_optimal, pl.ocp.solve

        def counting_still(*a):
            ok = still(*a)
            calls["reused"] += ok
            return ok

        def counting_solve(x0, bounds, lead, warm=None, *rest, **kw):
            calls["warm_solves"] += warm is not None
            return solve(x0, bounds, lead, warm, *rest, **kw)

        monkeypatch.setattr(pl, "_still_optimal", counting_still)
        monkeypatch.setattr(pl.ocp, "solve", counting_solve)
    checked = 0
    for q in _receding_steps(pl, np.random.default_rng(5), 30, p_change=1.0, overspeed=True):
        calls["warm_solves"] = 0
        w = pl.plan(q)
        if bnb == "native":
            calls["reused"] += pl.last_bnb_counts["reused"]
            calls["seeded"] += pl.last_bnb_counts["seeded"]
        else:
            calls["seeded"] += calls["warm_solves"] >= 2   # the root and the seed at the previous K
        if w.status.solver_status != "optimal":
            continue  # a reduced exact penalty changes the objective's scale
        ref = _enumerated_optimum(pl, q)
        if ref is None:
            continue  # a start so far beyond a bound that some P(K) exhausts double precision at 1e8
        checked += 1
        assert abs(w.status.objective - ref) <= 1e-7 * max(1.0, abs(ref)), (w.status.objective, ref)
    assert checked >= 20 and calls["reused"] > 0 and calls["seeded"] > 0, (checked, calls)


def test_dual_bound_cutoff_is_a_valid_lower_bound():
    """A solve given a cutoff stops only when its Lagrangian dual bound exceeds the cutoff, and that
    bound never exceeds the true optimum: with the cutoff just above the optimum the solve must run
    to convergence; with a cutoff below it, it either converges or stops with a bound between the
    two. Instances from both samplers (starts above the limit give multipliers near rho)."""
    pl = make_planner("mpc", CFG, warm_start=False)
    rng = np.random.default_rng(11)
    n_cut = 0
    for i in range(60):
        p, _ = sample_problem(rng, CFG, overspeed=i % 2 == 1)
        ks = pl.crossing_stages(p)
        k = int(rng.integers(1, CFG.horizon + 2))
        k = k if k in ks else 1
        ref = pl.solve_crossing(p, k)
        if not ref.ok or ref.penalty < pl.ocp.rho:
            continue
        gap = 1e-6 * max(1.0, abs(ref.objective))
        above = pl.solve_crossing(p, k, cutoff=ref.objective + gap)
        assert above.ok and not above.cut_off, (i, above.status)
        assert abs(above.objective - ref.objective) <= 1e-7 * max(1.0, abs(ref.objective))
        below = pl.solve_crossing(p, k, cutoff=ref.objective - 1e3 * gap - 1.0)
        if below.cut_off:
            n_cut += 1
            assert ref.objective - 1e3 * gap - 1.0 < below.objective <= ref.objective + gap, (i, below.objective)
            assert below.iterations < ref.iterations
        else:
            assert below.ok and abs(below.objective - ref.objective) <= 1e-7 * max(1.0, abs(ref.objective))
    assert n_cut >= 10, n_cut


@pytest.mark.parametrize("bnb", ["native", "python"])
@pytest.mark.parametrize("which", ["best", "worst"])
def test_a_crossing_solved_only_at_a_reduced_penalty_is_bounded_not_compared(which, bnb):
    """A P(K) solved only with a reduced exact penalty has an objective on another scale: the
    branch-and-bound uses it as a lower bound (and the same plan re-evaluated at rho as a
    candidate), so it never claims a wrong optimum; when that K is the optimum it says the plan is
    not proven."""
    rng = np.random.default_rng(21)
    checked = {True: 0, False: 0}
    while sum(checked.values()) < 8:
        p, info = sample_problem(rng, CFG, p_change=1.0, overspeed=True)
        pl = make_planner("mpc", CFG, warm_start=False, bnb=bnb)
        if len(pl.crossing_stages(p)) == 1:
            continue
        objs = [pl.solve_crossing(p, k) for k in pl.crossing_stages(p)]
        if any(r.penalty < pl.ocp.rho or not r.ok for r in objs):
            continue
        f = np.array([r.objective for r in objs])
        ref = f.min()
        k0 = int(np.argmin(f) if which == "best" else np.argmax(f)) + 1
        # fault injection: every solve of P(k0) fails at the configured exact penalty (as a start
        # far beyond a bound sometimes does), so the C solver takes its real reduced-penalty path
        faulty = make_planner("mpc", CFG, warm_start=False, bnb=bnb, faults=SolveFaults(fail_crossing=k0))
        plan = faulty.plan(p)
        tol = 1e-7 * max(1.0, abs(ref))
        assert np.all(np.isfinite(plan.states)) and not plan.status.fallback_used
        assert plan.status.objective >= ref - tol, (plan.status.objective, ref)
        if plan.status.globally_optimal:
            assert abs(plan.status.objective - ref) <= tol, (plan.status, ref)
        else:
            assert plan.status.solver_status == "reduced_penalty"
            assert "not proven globally optimal" in plan.status.message, plan.status.message
        if which == "worst":
            assert abs(plan.status.objective - ref) <= tol  # the optimum is elsewhere and still found
        checked[plan.status.globally_optimal] += 1
    if which == "best":
        assert checked[False] >= 1, checked  # some instance where the optimum itself was unsolvable at rho


def test_native_bookkeeping_equals_numpy():
    """The C helpers for the branch-and-bound's bookkeeping (crossing stage, violation prefix sums,
    true hard-row violation), called through their bindings, agree with numpy versions of their
    definitions on random trajectories."""
    from plannetx_ros.core.planners import _native

    try:
        lib = _native.load()
    except _native.NativeSolverUnavailable:
        pytest.skip("no C compiler: the numpy definitions are the only ones")
    n, stol = CFG.horizon, 1e-7
    box_lo = np.array([CFG.v_min, CFG.a_min, CFG.j_min])
    box_hi = np.array([CFG.v_max, CFG.a_max, CFG.j_max])
    rng = np.random.default_rng(4)
    for i in range(200):
        X = np.empty((n + 1, 4))
        X[:, 0] = np.cumsum(rng.uniform(0.0, 8.0, n + 1))
        X[:, 1] = rng.uniform(-1.0, 40.0, n + 1)
        X[:, 2] = rng.uniform(-7.0, 5.0, n + 1)
        X[:, 3] = rng.uniform(-6.0, 6.0, n + 1)
        v1, v2 = rng.uniform(5.0, 40.0, 2)
        sc = float(X[rng.integers(1, n + 1), 0]) + (0.0 if i % 3 == 0 else rng.uniform(-3.0, 3.0))
        drop = v2 < v1
        vb, vr, va = min(CFG.v_max, v1), min(CFG.v_max, max(v1, v2)), min(CFG.v_max, v2)
        sums = np.empty((3, n + 1))
        k = lib.plx_violation_sums(n, X.ctypes.data, vb, vr, va, sc, 1 if drop else 2, stol, sums.ctypes.data)
        s, v = X[1:, 0], X[1:, 1]
        crossed = np.nonzero(s > sc + stol)[0] if drop else np.nonzero(s >= sc - stol)[0]
        assert k == (crossed[0] + 1 if crossed.size else n + 1)
        per = np.maximum(v[None] - np.array([[vb], [vr], [va]]), 0.0)
        per[0 if drop else 2] += np.maximum(s - sc, 0.0) if drop else np.maximum(sc - s, 0.0)
        ref_sums = np.concatenate([np.zeros((3, 1)), np.cumsum(per, axis=1)], axis=1)
        np.testing.assert_allclose(sums, ref_sums, rtol=1e-12, atol=1e-12)
        change = bool(i % 2)
        vhi = np.where(s < sc - stol, v1, np.where(s > sc + stol, v2, max(v1, v2))) if change else np.full(n, v1)
        vhi = np.minimum(vhi, CFG.v_max)
        Y = X[1:, 1:]
        ref = max((box_lo - Y).max(), (Y[:, 1:] - box_hi[1:]).max(), (v - vhi).max(), 0.0)
        got = lib.plx_true_violation(n, X.ctypes.data, box_lo.ctypes.data, box_hi.ctypes.data, v1, v2,
                                     sc if change else 0.0, int(change), stol)
        assert got == pytest.approx(ref, rel=1e-12, abs=1e-12)


def test_native_branch_and_bound_equals_the_python_reference():
    """plx_bnb (C) and MpcPlanner._solve (Python) make the same solves in the same order: the same
    plans bit for bit, crossing stages, convex solves and IPM iterations, cold and warm, on both
    samplers (the reference documents the algorithm; the C one saves the Python per solve)."""
    native, ref = make_planner("mpc", CFG), make_planner("mpc", CFG, bnb="python")
    if native.bnb != "native":
        pytest.skip("no C compiler: only the Python branch-and-bound exists")
    rng = np.random.default_rng(8)
    n_multi = 0
    for i in range(40):
        p, _ = sample_problem(rng, CFG, p_change=1.0, overspeed=i % 2 == 1)
        native.reset()
        ref.reset()
        plans = [(native.plan(p), ref.plan(p))]
        if not plans[0][0].status.fallback_used:
            q = next_step_problem(p, plans[0][0].states, CFG.t_d)
            plans.append((native.plan(q), ref.plan(q)))
        for a, b in plans:
            sa, sb = a.status, b.status
            assert np.array_equal(a.states, b.states) and np.array_equal(a.controls, b.controls), i
            assert (sa.objective, sa.crossing_stage, sa.convex_solves, sa.iterations, sa.solver_status,
                    sa.globally_optimal) == (sb.objective, sb.crossing_stage, sb.convex_solves, sb.iterations,
                                             sb.solver_status, sb.globally_optimal), (i, sa, sb)
            n_multi += sa.convex_solves >= 3
    assert n_multi >= 10, n_multi
    with pytest.raises(ValueError, match="bnb"):
        make_planner("mpc", CFG, bnb="fortran")


@pytest.mark.parametrize("bnb", ["native", "python"])
def test_bench_mpc_command_reports_both_starts(tmp_path, bnb):
    """`plannetx-ros bench mpc` end to end on a few instances (real solves): the JSON names the
    branch-and-bound used and has ordered quantiles, iterations and no failures."""
    import json

    from plannetx_ros.cli import main

    out = tmp_path / "bench.json"
    assert main(["bench", "mpc", "--instances", "4", "--repeats", "2", "--overspeed", "--bnb", bnb,
                 "--json", str(out)]) == 0
    res = json.loads(out.read_text())["summary"]
    assert res["bnb"] == bnb and res["overspeed"] and res["instances"] == 4
    for key in ("cold", "warm"):
        q = res[key]
        assert 0.0 < q["median_ms"] <= q["p95_ms"] <= q["max_ms"], q
    assert res["failures"] == {"cold": 0, "warm": 0}


@pytest.mark.parametrize("horizon", [6, 45])
def test_native_branch_and_bound_sizes_its_workspace_by_the_horizon(horizon):
    """plx_bnb's node list and solution slots scale with N: other horizons give the same plans as
    the Python reference (cold and warm, limit changes and starts above the limit)."""
    import dataclasses

    cfg = dataclasses.replace(CFG, horizon=horizon)
    native, ref = make_planner("mpc", cfg), make_planner("mpc", cfg, bnb="python")
    if native.bnb != "native":
        pytest.skip("no C compiler: only the Python branch-and-bound exists")
    rng = np.random.default_rng(horizon)
    for i in range(12):
        p, _ = sample_problem(rng, cfg, p_change=1.0, overspeed=i % 2 == 1)
        native.reset()
        ref.reset()
        a, b = native.plan(p), ref.plan(p)
        pairs = [(a, b)]
        if not a.status.fallback_used:
            q = next_step_problem(p, a.states, cfg.t_d)
            pairs.append((native.plan(q), ref.plan(q)))
        for x, y in pairs:
            assert x.states.shape == (horizon + 1, 4) and np.array_equal(x.states, y.states), i
            assert (x.status.crossing_stage, x.status.convex_solves, x.status.iterations) == \
                (y.status.crossing_stage, y.status.convex_solves, y.status.iterations), (i, x.status, y.status)
