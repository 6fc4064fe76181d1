"""The MPC started from a learned plan (``MpcPlanner.plan(problem, guess=...)``) and its use in
``plannetx_safe``: the same global optimum as the cold MPC, fewer IPM iterations on the problems the
chain hands it, the C branch-and-bound equal to its Python reference, and the chain's status naming the
start."""
from __future__ import annotations

import numpy as np
import pytest

from plannetx_ros.core.canonical import canonical_problem
from plannetx_ros.core.config import OcpConfig
from plannetx_ros.core.planners import make_planner
from plannetx_ros.core.planners.learned import shipped_checkpoint
from plannetx_ros.core.sampling import sample_problem
from plannetx_ros.core.scenarios.synthetic import synthetic_suite
from plannetx_ros.core.sim.closed_loop import run_closed_loop
from plannetx_ros.core.types import Plan, PlanningProblem

CFG = OcpConfig()


@pytest.fixture(scope="module")
def learned():
    if not shipped_checkpoint("plannetx").exists():
        pytest.skip("no shipped plannetx checkpoint in plannetx_ros/models")
    return make_planner("plannetx", CFG)


class _Recorder:
    """The chain as a Planner that records the problems it hands the MPC (the public Planner seam)."""

    def __init__(self, chain) -> None:
        self.chain, self.name, self.config = chain, chain.name, chain.config
        self.rejected: list[PlanningProblem] = []

    def reset(self) -> None:
        self.chain.reset()

    def plan(self, problem: PlanningProblem) -> Plan:
        plan = self.chain.plan(problem)
        if plan.status.solver_status != "network":
            self.rejected.append(problem)
        return plan


@pytest.fixture(scope="module")
def chain_problems(learned) -> list[PlanningProblem]:
    """Canonical problems of real closed loops (the first 11 synthetic scenarios, one per kind) where
    the shipped plannetx's plan fails the check, i.e. where plannetx_safe calls the MPC."""
    rec = _Recorder(make_planner("plannetx_safe", CFG, budget_s=0.0))
    for sc in synthetic_suite(limit=11, cfg=CFG):
        run_closed_loop(sc, rec)
    assert len(rec.rejected) >= 30, len(rec.rejected)
    return [canonical_problem(p, CFG) for p in rec.rejected]


def test_learned_start_keeps_the_cold_optimum_with_fewer_iterations(learned, chain_problems):
    cold = make_planner("mpc", CFG, warm_start=False)
    started = make_planner("mpc", CFG, warm_start=False)
    it_cold = it_guess = compared = 0
    for p in chain_problems:
        guess = learned.plan(p)
        a, b = cold.plan(p), started.plan(p, guess=guess)
        assert started.last_start == "guess" and cold.last_start == "cold"
        assert b.status.solver_status == a.status.solver_status and not b.status.fallback_used
        it_cold += a.status.iterations
        it_guess += b.status.iterations
        rel = abs(b.status.objective - a.status.objective) / max(1.0, abs(a.status.objective))
        if a.status.success:
            # the same plan within the solver's tolerance (its relative stopping test: the two
            # starts stop at different interior points, up to ~5e-6 relative apart)
            assert rel <= 1e-5, (rel, a.status, b.status)
            np.testing.assert_allclose(b.states, a.states, atol=1e-2)
            compared += 1
        else:
            # a least-violating plan (an unavoidable violation): its objective carries the exact
            # penalty or the distance slack's weight, and the IPM's relative stopping test scales
            # with them, so 1e-5 relative is the solver's tolerance there (metres of terminal s)
            assert rel <= 1e-4, (rel, a.status, b.status)
    assert compared >= 10, compared
    # fewer IPM iterations in all: about 0.85x on these few problems, about 0.6x of the mean on 2000
    # closed-loop problems (BENCHMARKS.md, "MPC warm start from the learned plan")
    assert it_guess < 0.9 * it_cold, (it_guess, it_cold)


def test_learned_start_native_equals_the_python_reference(learned, chain_problems):
    native = make_planner("mpc", CFG, warm_start=False)
    if native.bnb != "native":
        pytest.skip("no C compiler: only the Python branch-and-bound exists")
    ref = make_planner("mpc", CFG, warm_start=False, bnb="python")
    rng = np.random.default_rng(4)
    sampled = [canonical_problem(sample_problem(rng, CFG, p_change=1.0, overspeed=i % 2 == 1)[0], CFG)
               for i in range(20)]
    for p in chain_problems[::3] + sampled:
        guess = learned.plan(p)
        a, b = native.plan(p, guess=guess), ref.plan(p, guess=guess)
        assert native.last_start == ref.last_start == "guess"
        assert np.array_equal(a.states, b.states) and np.array_equal(a.controls, b.controls)
        sa, sb = a.status, b.status
        assert (sa.objective, sa.crossing_stage, sa.convex_solves, sa.iterations) == \
            (sb.objective, sb.crossing_stage, sb.convex_solves, sb.iterations)


def test_shifted_solution_comes_before_the_guess(learned, chain_problems):
    from plannetx_ros.core.sampling import next_step_problem

    mpc = make_planner("mpc", CFG)
    p = chain_problems[0]
    first = mpc.plan(p, guess=learned.plan(p))
    assert mpc.last_start == "guess"
    q = next_step_problem(p, first.states, CFG.t_d)
    mpc.plan(q, guess=learned.plan(canonical_problem(q, CFG)))
    assert mpc.last_start == "shifted"


def test_guess_must_be_a_plan_of_the_horizon(learned):
    mpc = make_planner("mpc", CFG)
    p = PlanningProblem([0.0, 20.0, 0.0, 0.0], None, (20.0, 10.0, 150.0))
    with pytest.raises(ValueError, match="guess must be a Plan with 30 controls"):
        mpc.plan(p, guess=np.zeros(30))   # type: ignore[arg-type]
    assert mpc.last_start == ""


@pytest.mark.parametrize("budget_s", [0.0, 0.5])
def test_chain_starts_its_mpc_from_the_learned_plan(learned, chain_problems, budget_s):
    """Without and with a time budget: the MPC stage starts from the rejected learned plan when the
    MPC holds no shifted solution, says so, and returns the cold MPC's optimum."""
    chain = make_planner("plannetx_safe", CFG, budget_s=budget_s)
    cold = make_planner("mpc", CFG, warm_start=False)
    for p in chain_problems[:6]:
        chain.reset()
        plan = chain.plan(p)
        st = plan.status
        assert st.solver_status.startswith("mpc_"), st
        assert "MPC plan (started from the learned plan)" in st.message, st.message
        assert chain.mpc.last_start == "guess"
        ref = cold.plan(p)
        assert abs(st.objective - ref.status.objective) <= 1e-6 * max(1.0, abs(ref.status.objective))
        assert st.iterations == make_planner("mpc", CFG, warm_start=False).plan(
            p, guess=learned.plan(p)).status.iterations
    assert chain.stage_counts["mpc"] == 6
