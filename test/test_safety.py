"""The OCP's rows and their check (core.constraints), canonical problems, the braking plan, honest
learned statuses and the ``plannetx_safe`` fallback chain."""
from __future__ import annotations

import math

import numpy as np
import pytest

from plannetx_ros.core.canonical import canonical_problem
from plannetx_ros.core.config import OcpConfig
from plannetx_ros.core.constraints import ROWS, SLACK_TOL, SPEED_LIMIT_TOL, check_plan, safety_distance
from plannetx_ros.core.dynamics import rollout
from plannetx_ros.core.planners import make_planner
from plannetx_ros.core.planners.convex import SolveFaults
from plannetx_ros.core.planners.fallback import braking_plan
from plannetx_ros.core.planners.learned import shipped_checkpoint
from plannetx_ros.core.prediction import predict_lead
from plannetx_ros.core.sampling import sample_problem
from plannetx_ros.core.types import PlanningProblem

CFG = OcpConfig()
N = CFG.horizon


def _cruise(v: float, s0: float = 0.0) -> np.ndarray:
    """States (N+1, 4) at constant speed v from s0."""
    t = np.arange(N + 1) * CFG.t_d
    return np.stack([s0 + v * t, np.full(N + 1, v), np.zeros(N + 1), np.zeros(N + 1)], axis=1)


# ------------------------------------------------------------------------------------------ rows
def test_safety_distance_formula():
    assert safety_distance(CFG, 20.0, 10.0) == pytest.approx((400 - 100) / 10.0 + 20.0)
    assert safety_distance(CFG, 0.0, 10.0) == CFG.d_min
    np.testing.assert_allclose(safety_distance(CFG, np.array([0.0, 20.0]), np.array([10.0, 10.0])), [2.5, 50.0])


@pytest.mark.parametrize("row,edit,expect", [
    ("v_min", lambda X: X.__setitem__((7, 1), -0.25), 0.25),
    ("v_max", lambda X: X.__setitem__((7, 1), CFG.v_max + 0.5), 0.5),
    ("a_min", lambda X: X.__setitem__((3, 2), CFG.a_min - 0.3), 0.3),
    ("a_max", lambda X: X.__setitem__((3, 2), CFG.a_max + 0.2), 0.2),
    ("j_min", lambda X: X.__setitem__((30, 3), CFG.j_min - 1.5), 1.5),
    ("j_max", lambda X: X.__setitem__((1, 3), CFG.j_max + 2.0), 2.0),
])
def test_check_plan_names_each_hard_row(row, edit, expect):
    X = _cruise(10.0)
    edit(X)
    c = check_plan(CFG, X, PlanningProblem(X[0]))
    assert c.violation[row] == pytest.approx(expect)
    also = {"v_max": "speed_limit"}.get(row)   # the default limit equals v_max
    assert all(v == 0.0 for r, v in c.violation.items() if r not in (row, also))
    assert not c.ok() and c.broken()[0][0] == row and c.message()
    assert c.max_hard == pytest.approx(expect) and c.max_slack == 0.0


def test_check_plan_speed_limit_and_distance_by_hand():
    X = _cruise(20.0)                      # s_k = 4 k
    # limit 25 before s = 40, 15 after: stages with s > 40 (k >= 11) exceed by 5 m/s
    c = check_plan(CFG, X, PlanningProblem(X[0], None, (25.0, 15.0, 40.0)))
    assert c.violation["speed_limit"] == pytest.approx(5.0) and "speed limit" in c.message()
    # a change the plan never reaches: no violation
    c2 = check_plan(CFG, X, PlanningProblem(X[0], None, (25.0, 15.0, 200.0)))
    assert c2.violation["speed_limit"] == 0.0
    # a lead standing 30 m ahead: need at v = 20, vl = 0 is 40 + 20 = 60 m; the gap shrinks by 4 m a stage
    lead = np.tile([30.0, 0.0, 0.0], (N + 1, 1))
    c3 = check_plan(CFG, X, PlanningProblem(X[0], lead, (36.0, 36.0, math.inf)))
    gaps = 30.0 - X[1:, 0]
    assert c3.max_slack == pytest.approx(float(np.max(60.0 - gaps)))
    assert not c3.ok() and "safety distance" in c3.message()
    c4 = check_plan(CFG, X, PlanningProblem(X[0], lead + [1e3, 0, 0], (36.0, 36.0, math.inf)))
    assert c4.ok() and c4.message() == ""
    assert set(c4.violation) == set(ROWS)


def test_check_plan_non_finite():
    X = _cruise(10.0)
    X[4, 2] = np.nan
    c = check_plan(CFG, X, PlanningProblem(_cruise(10.0)[0]))
    assert not c.finite and not c.ok() and "not finite" in c.message()


# ------------------------------------------------------------------------------------- canonical
def test_canonical_forms_keep_the_mpc_optimum():
    mpc = make_planner("mpc", CFG, warm_start=False)
    x0 = np.array([100.0, 15.0, 0.5, 0.0])
    cases = [
        (PlanningProblem(x0, None, (10.0, 20.0, 60.0)), (20.0, 20.0, math.inf), False),    # change passed
        (PlanningProblem(x0, None, (20.0, 10.0, 2000.0)), (20.0, 20.0, math.inf), False),  # out of reach
        (PlanningProblem(x0, None, (16.0, 5.0, 210.0)), (16.0, 16.0, math.inf), False),    # out of reach at 16 m/s
        (PlanningProblem(x0, None, (50.0, 50.0, math.inf)), (CFG.v_max, CFG.v_max, math.inf), False),
        (PlanningProblem(x0, predict_lead(100.0 + 900.0, 10.0, 0.0, N, CFG.t_d, CFG.t_acc), (30.0, 30.0, math.inf)),
         (30.0, 30.0, math.inf), True),                                                    # lead out of reach
    ]
    for p, limit, lead_removed in cases:
        q = canonical_problem(p, CFG)
        assert q.speed_limit.as_tuple() == limit
        assert (q.lead is None) == (lead_removed or p.lead is None)
        a, b = mpc.plan(p), mpc.plan(q)
        np.testing.assert_allclose(a.states, b.states, atol=1e-5)
    p = PlanningProblem(x0, predict_lead(140.0, 10.0, 0.0, N, CFG.t_d, CFG.t_acc), (30.0, 20.0, 150.0))
    assert canonical_problem(p, CFG) is p    # nothing applies: the same object


# ---------------------------------------------------------------------------------------- braking
def test_braking_plan_never_reverses_and_stops_exactly():
    rng = np.random.default_rng(0)
    for i in range(400):
        v0 = rng.uniform(0.0, 3.0) if i % 2 else rng.uniform(0.0, CFG.v_max)
        x0 = np.array([0.0, v0, rng.uniform(CFG.a_min, CFG.a_max), rng.uniform(CFG.j_min, CFG.j_max)])
        X, U = braking_plan(CFG, x0)
        np.testing.assert_allclose(rollout(x0, U, CFG.t_d), X, atol=1e-9)
        assert X[:, 1].min() >= 0.0
        stopped = np.flatnonzero(X[:, 1] == 0.0)
        if v0 >= 2.0 and x0[2] >= -3.0:   # a feasible start: the boxes hold; once stopped it stands still
            if stopped.size:
                assert np.all(X[stopped[0]:, 1:] == 0.0)
            assert X[1:, 2].min() >= CFG.a_min - 1e-9 and np.abs(X[1:, 3]).max() <= CFG.j_max + 1e-9
    X, _ = braking_plan(CFG, np.array([0.0, 1.0, 0.0, 0.0]))
    assert X[-1, 1] == 0.0   # a slow start stops within the horizon


# ---------------------------------------------------------------------------- learned and chain
def _need_shipped():
    if not shipped_checkpoint("plannetx").exists():
        pytest.skip("no shipped plannetx checkpoint in plannetx_ros/models")


def test_learned_status_is_honest_on_random_problems():
    _need_shipped()
    planner = make_planner("plannetx", CFG)
    rng = np.random.default_rng(5)
    seen_bad = 0
    for _ in range(200):
        p, _ = sample_problem(rng, CFG, overspeed=True)
        plan = planner.plan(p)
        c = check_plan(CFG, plan.states, p)
        assert plan.status.success == c.ok()
        if not c.ok():
            seen_bad += 1
            assert plan.status.message == c.message()
    assert seen_bad > 0   # the distribution includes infeasible starts: some plans must be flagged
    huge = PlanningProblem([1e300, 30.0, 0.0, 0.0], np.tile([1e300 + 50.0, 30.0, 0.0], (N + 1, 1)))
    assert not planner.plan(huge).status.success


class _Fixed:
    """A stand-in learned model with a fixed answer, injected through the chain's public attribute."""

    def __init__(self, real, mode):
        self.real, self.mode = real, mode

    def plan(self, problem):
        import dataclasses as dc

        plan = self.real.plan(problem)
        if self.mode == "nan":
            X, U = braking_plan(CFG, problem.x0)
            from plannetx_ros.core.types import Plan, PlanStatus
            return Plan(X, U, PlanStatus("plannetx", False, "fallback", 0.0, fallback_used=True,
                                         message="safe braking plan: non-finite network output"))
        if self.mode == "violate":
            return dc.replace(plan, status=dc.replace(plan.status, success=False,
                                                      message="safety distance broken by up to 3.000 m"))
        return plan


def test_chain_stages_each_forced():
    _need_shipped()
    chain = make_planner("plannetx_safe", CFG, budget_s=0.0)
    real = chain.learned
    p = PlanningProblem([0.0, 20.0, 0.0, 0.0], predict_lead(60.0, 20.0, 0.0, N, CFG.t_d, CFG.t_acc))
    chain.learned = _Fixed(real, "violate")
    plan = chain.plan(p)
    assert plan.status.solver_status.startswith("mpc_") and plan.status.success
    assert "learned plan rejected" in plan.status.message and "stage mpc" in plan.status.message
    chain.learned = _Fixed(real, "nan")
    assert chain.plan(p).status.solver_status.startswith("mpc_")
    # an MPC that fails: the braking plan, success False, and the status says why
    plan = make_broken_mpc_chain(real).plan(p)
    assert plan.status.solver_status == "braking" and not plan.status.success and plan.status.fallback_used
    assert "MPC" in plan.status.message and plan.states[:, 1].min() >= 0.0
    chain.learned = real
    ok = chain.plan(PlanningProblem([0.0, 20.0, 0.0, 0.0], None, (20.0, 20.0, math.inf)))
    assert ok.status.solver_status in ("network", "mpc_optimal")


class _FailingMpc:
    name = "mpc"
    last_start = "cold"

    def plan(self, problem, guess=None, time_limit_s=None):
        X, U = braking_plan(CFG, problem.x0)
        from plannetx_ros.core.types import Plan, PlanStatus
        return Plan(X, U, PlanStatus("mpc", False, "fallback", 0.0, fallback_used=True,
                                     message="safe braking plan: convex solve: max_iter"))

    def reset(self):
        pass


def make_broken_mpc_chain(real, mpc=None, budget_s=0.0):
    chain = make_planner("plannetx_safe", CFG, budget_s=budget_s)
    chain.learned = _Fixed(real, "violate")
    chain.mpc = mpc or _FailingMpc()
    return chain


def test_chain_mpc_stage_never_reverses_within_the_step():
    """Near standstill behind a stopped car (a state of the closed loop on USA_US101-4), the MPC's first
    snap leaves the ego no way to stop without reversing (the OCP bounds v at the stages only); the
    chain's MPC stage raises it to the stop bound, follows it with the braking plan and says so."""
    _need_shipped()
    from plannetx_ros.core.dynamics import cubic_min, stop_margin

    x0 = np.array([24.288074701190986, 0.002680859766855329, -0.03333213007151932, 0.27882028756859056])
    p = PlanningProblem(x0, predict_lead(26.788210775057564, 0.0, 0.0, N, CFG.t_d, CFG.t_acc), (30.0, 30.0, math.inf))
    bare = make_planner("mpc", CFG).plan(p)
    assert stop_margin(x0, bare.controls[0], CFG.t_d, CFG.j_max) < 0.0   # the case is real for the MPC
    chain = make_planner("plannetx_safe", CFG, budget_s=0.0)
    chain.learned = _Fixed(chain.learned, "violate")
    plan = chain.plan(p)
    assert plan.status.solver_status.startswith("mpc_") and "so that the ego can stop" in plan.status.message
    u0 = float(plan.controls[0])
    assert u0 > bare.controls[0] and stop_margin(x0, u0, CFG.t_d, CFG.j_max) >= 0.0
    assert cubic_min(x0[1], x0[2], x0[3] / 2.0, u0 / 6.0, CFG.t_d) >= 0.0   # v >= 0 all through the step
    np.testing.assert_allclose(plan.states, rollout(x0, plan.controls, CFG.t_d), atol=1e-9)
    assert plan.states[:, 1].min() >= 0.0 and plan.status.success == check_plan(CFG, plan.states, p).ok()
    # away from standstill the MPC's plan passes through unchanged
    q = PlanningProblem([0.0, 20.0, 0.0, 0.0], predict_lead(60.0, 20.0, 0.0, N, CFG.t_d, CFG.t_acc))
    ref = make_planner("mpc", CFG).plan(q)
    got = chain.plan(q)
    assert "so that the ego can stop" not in got.status.message
    np.testing.assert_allclose(got.controls, ref.controls, atol=1e-6)


class _TimedMpc(_FailingMpc):
    """An MPC that records the time limit the chain hands it and runs out of it on every call but
    the ``ok``-th (which it passes to the real MPC)."""

    def __init__(self, real, ok):
        self.real, self.ok, self.limits = real, ok, []

    def plan(self, problem, guess=None, time_limit_s=None):
        self.limits.append(time_limit_s)
        if len(self.limits) == self.ok:
            return self.real.plan(problem, guess=guess, time_limit_s=time_limit_s)
        X, U = braking_plan(CFG, problem.x0)
        from plannetx_ros.core.types import Plan, PlanStatus
        return Plan(X, U, PlanStatus("mpc", False, "time_limit", 0.0, fallback_used=True, convex_solves=3,
                                     message="safe braking plan: no plan within the time limit"))


def test_chain_budget_gives_braking_plan_in_time():
    """The chain hands the MPC the time left of its budget; an MPC that runs out of it gives the
    braking plan and the status says so; the next call plans with the MPC again (nothing is left
    running); a budget already spent by the learned plan skips the MPC; a generous budget changes
    nothing."""
    _need_shipped()
    p = PlanningProblem([0.0, 25.0, 0.0, 0.0], predict_lead(80.0, 15.0, -1.0, N, CFG.t_d, CFG.t_acc),
                        (25.0, 10.0, 120.0))
    chain = make_planner("plannetx_safe", CFG, budget_s=0.1)
    mpc = _TimedMpc(chain.mpc, ok=2)
    chain.learned, chain.mpc = _Fixed(chain.learned, "violate"), mpc
    plan = chain.plan(p)
    st = plan.status
    assert st.solver_status == "braking" and not st.success and st.fallback_used
    assert "MPC did not answer within the budget of 100 ms (3 convex solves started)" in st.message, st.message
    np.testing.assert_allclose(plan.states, braking_plan(CFG, p.x0)[0])
    assert chain.plan(p).status.solver_status == "mpc_optimal"
    assert len(mpc.limits) == 2 and all(0.0 < t < 0.1 for t in mpc.limits)
    assert chain.stage_counts == {"network": 0, "mpc": 1, "braking": 1}
    tight = make_planner("plannetx_safe", CFG, budget_s=1e-9)
    tight.learned = _Fixed(tight.learned, "violate")
    plan = tight.plan(p)
    st = plan.status
    assert st.solver_status == "braking" and not st.success and st.fallback_used
    assert "within the budget of 1e-06 ms (no time left after the learned plan)" in st.message, st.message
    np.testing.assert_allclose(plan.states, braking_plan(CFG, p.x0)[0])
    free = make_planner("plannetx_safe", CFG, budget_s=10.0)
    inline = make_planner("plannetx_safe", CFG, budget_s=0.0)
    for chain in (free, inline):
        chain.learned = _Fixed(chain.learned, "violate")
    a, b = free.plan(p), inline.plan(p)
    assert a.status.solver_status == b.status.solver_status == "mpc_optimal"
    np.testing.assert_array_equal(a.controls, b.controls)
    assert tight.stage_counts == {"network": 0, "mpc": 0, "braking": 1}


@pytest.mark.parametrize("bnb", ["native", "python"])
def test_mpc_time_limit(bnb):
    """``MpcPlanner.plan(time_limit_s=...)``: checked before every convex solve, in C and in the Python
    reference alike. A search cut short is the braking plan with ``solver_status="time_limit"``; one
    that ends in time is the unlimited plan; the warm start of a cut-short plan is forgotten."""
    p = PlanningProblem([0.0, 25.0, 0.0, 0.0], predict_lead(80.0, 15.0, -1.0, N, CFG.t_d, CFG.t_acc),
                        (25.0, 10.0, 120.0))
    ref = make_planner("mpc", CFG, bnb=bnb, warm_start=False).plan(p)
    assert ref.status.convex_solves >= 3    # a search with several solves, so a limit can fall inside it
    mpc = make_planner("mpc", CFG, bnb=bnb)
    cut = mpc.plan(p, time_limit_s=1e-9)
    st = cut.status
    assert (st.solver_status, st.success, st.fallback_used, st.convex_solves) == ("time_limit", False, True, 0)
    assert "no plan within the time limit of 1e-06 ms" in st.message
    np.testing.assert_allclose(cut.states, braking_plan(CFG, p.x0)[0])
    # the braking plan's stage 1 is no MPC solution: the next plan from there starts cold
    nxt = PlanningProblem(cut.states[1], None, (25.0, 10.0, 120.0))
    mpc.plan(nxt)
    assert mpc.last_start == "cold"
    # cut short after k solves (fault injection: the limit counts as passed there, on any machine)
    n = ref.status.convex_solves
    for k in (1, n // 2, n - 1):
        cut = make_planner("mpc", CFG, bnb=bnb, warm_start=False, faults=SolveFaults(time_limit_after=k))
        st = cut.plan(p, time_limit_s=5.0).status
        assert (st.solver_status, st.convex_solves, st.fallback_used) == ("time_limit", k, True), (k, st)
        assert st.iterations > 0 and f"({k} convex solves started)" in st.message
        assert cut.plan(p).status.solver_status == "optimal"    # the fault acts only with a time limit
    full = make_planner("mpc", CFG, bnb=bnb, warm_start=False, faults=SolveFaults(time_limit_after=n))
    got = full.plan(p, time_limit_s=5.0).status   # the search ends with its n-th solve: never cut short
    assert (got.solver_status, got.convex_solves, got.iterations) == ("optimal", n, ref.status.iterations)
    assert abs(got.objective - ref.status.objective) <= 1e-12 * max(1.0, abs(ref.status.objective))
    timed = make_planner("mpc", CFG, bnb=bnb, time_limit_s=1e-9)   # the instance's default limit
    assert timed.plan(p).status.solver_status == "time_limit"
    assert timed.plan(p, time_limit_s=0.0).status.solver_status == "optimal"   # 0: none
    for bad in (-1.0, math.nan, 11.0, True, "1"):
        with pytest.raises(ValueError, match=r"time_limit_s must be a number in \[0, 10\] s"):
            mpc.plan(p, time_limit_s=bad)
        with pytest.raises(ValueError, match=r"time_limit_s must be a number in \[0, 10\] s"):
            make_planner("mpc", CFG, time_limit_s=bad)


def test_chain_never_accepts_a_broken_plan():
    _need_shipped()
    chain = make_planner("plannetx_safe", CFG, budget_s=0.0)
    rng = np.random.default_rng(11)
    for _ in range(150):
        p, _ = sample_problem(rng, CFG, overspeed=True)
        plan = chain.plan(p)
        c = check_plan(CFG, plan.states, p)
        if plan.status.success:
            assert c.ok(), plan.status.message
            assert c.violation["speed_limit"] <= SPEED_LIMIT_TOL and c.max_slack <= SLACK_TOL
        assert np.all(np.isfinite(plan.states))


def test_mpc_casadi_near_standstill():
    from plannetx_ros.core.sampling import next_step_problem

    mpc = make_planner("mpc_casadi", CFG)
    p = PlanningProblem(np.array([0.0, 0.5, -1.0, 0.0]), predict_lead(8.0, 0.0, 0.0, N, CFG.t_d, CFG.t_acc))
    for _ in range(3):
        plan = mpc.plan(p)
        assert not plan.status.fallback_used, plan.status.message
        p = next_step_problem(p, plan.states, CFG.t_d)


def test_row_excess_torch_matches_check_plan():
    """The training loss's rows (torch) agree with the one definition (check_plan) on random plans."""
    import torch

    from plannetx_ros.core.constraints import row_excess_torch
    from plannetx_ros.core.learning.dataset import problem_params

    rng = np.random.default_rng(2)
    for _ in range(40):
        p, _ = sample_problem(rng, CFG, overspeed=True)
        X = braking_plan(CFG, p.x0)[0] if rng.uniform() < 0.3 else _cruise(float(p.x0[1]))
        c = check_plan(CFG, X, p)
        P = problem_params(p, CFG)
        d, lim, vn = (t[0].numpy() for t in row_excess_torch(CFG, torch.as_tensor(X[None]), torch.as_tensor(P[None])))
        assert max(0.0, d.max()) == pytest.approx(c.violation["safety_distance"], abs=1e-9)
        assert max(0.0, vn.max()) == pytest.approx(c.violation["v_min"], abs=1e-12)
        # the speed-limit row: equal away from the change (check_plan lets s == s_change take either limit)
        assert max(0.0, lim.max()) >= c.violation["speed_limit"] - 1e-9


def test_box_excess_matches_check_plan():
    """The batched box rows (screening expert data) agree with check_plan's box rows, plan by plan."""
    from plannetx_ros.core.constraints import box_excess

    rng = np.random.default_rng(5)
    plans, problems = [], []
    for _ in range(60):
        p, _ = sample_problem(rng, CFG, overspeed=True)
        X = braking_plan(CFG, p.x0)[0] if rng.uniform() < 0.3 else _cruise(float(p.x0[1]))
        X = X + rng.normal(0.0, 2.0, X.shape) * (rng.uniform() < 0.5)   # half of them break boxes
        plans.append(X)
        problems.append(p)
    got = box_excess(CFG, np.stack(plans))
    boxes = ("v_min", "v_max", "a_min", "a_max", "j_min", "j_max")
    want = [max(check_plan(CFG, X, p).violation[r] for r in boxes) for X, p in zip(plans, problems)]
    assert got == pytest.approx(want, abs=1e-12)
    assert (got > 0).sum() >= 20 and (got == 0).sum() >= 20


def test_canonical_form_is_exact_on_random_problems():
    """Over random problems (changes and leads, starts inside and beyond the boxes) the MPC's plan of
    a problem equals that of its canonical form wherever a rule applied."""
    mpc = make_planner("mpc", CFG, warm_start=False)
    rng = np.random.default_rng(8)
    changed = 0
    for _ in range(600):
        p, _ = sample_problem(rng, CFG, p_change=0.8, overspeed=True, widened=True)
        q = canonical_problem(p, CFG)
        if q is p:
            continue
        changed += 1
        np.testing.assert_allclose(mpc.plan(p).states, mpc.plan(q).states, atol=2e-4)
    assert changed > 20
