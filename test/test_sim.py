"""The ROS-free closed loop, and the runtime pieces the planner node is built from."""
from __future__ import annotations

import math
import subprocess
import sys
import time

import numpy as np
import pytest

from plannetx_ros.core import dynamics
from plannetx_ros.core.config import OcpConfig
from plannetx_ros.core.planners import make_planner
from plannetx_ros.core.runtime import BackendPool, InputBuffer, PlannerRuntimeConfig
from plannetx_ros.core.runtime.player import PlayerConfig, control_at
from plannetx_ros.core.scenarios import builtin_suite, make_scenario
from plannetx_ros.core.sim import ClosedLoopSim, run_closed_loop, safety_distance
from plannetx_ros.core.types import Plan, PlanStatus, SpeedLimit

CFG = OcpConfig()


class ConstantSnap:
    """A 'planner' that always returns the same snap (to provoke collisions and violations)."""

    name = "constant"

    def __init__(self, u: float) -> None:
        self.u, self.config = u, CFG

    def plan(self, problem):
        U = np.full(CFG.horizon, self.u)
        return Plan(dynamics.rollout(problem.x0, U, CFG.t_d), U,
                    PlanStatus(planner=self.name, success=True, solver_status="const", solve_time_s=0.0))

    def reset(self):
        pass


def test_mpc_closed_loop_is_collision_free_and_respects_limits():
    planner = make_planner("mpc", CFG)
    for sc in builtin_suite(1):
        res = run_closed_loop(sc, planner)
        s = res.summary()
        assert not res.collided, sc.name
        assert s["max_speed_excess_mps"] == 0.0, sc.name
        assert s["steps"] == sc.n_steps(CFG.t_d) == len(res.statuses)
        assert res.ego.shape == (s["steps"] + 1, 4)


def test_ego_follows_the_exact_dynamics_of_the_applied_controls():
    res = run_closed_loop(make_scenario("speed_limit_up", 1), make_planner("mpc", CFG))
    assert np.allclose(res.ego, dynamics.rollout(res.ego[0], res.controls, CFG.t_d), atol=1e-9)


def test_collision_is_detected():
    res = run_closed_loop(make_scenario("braking", 1), ConstantSnap(0.0), CFG)  # keeps its speed
    assert res.collided and res.summary()["collision"]
    first = next(e for e in res.events if e.kind == "collision")
    assert first.value <= 0.0 and res.gaps[first.k] <= 0.0
    assert res.count("safety_distance") > 0


def test_speed_limit_and_box_violations_are_detected():
    res = run_closed_loop(make_scenario("speed_limit_down", 2), ConstantSnap(0.0), CFG)  # keeps its speed
    assert res.summary()["max_speed_excess_mps"] > 5.0 and not res.collided
    res = run_closed_loop(make_scenario("speed_limit_up", 0), ConstantSnap(5.0), CFG)
    assert res.count("box") > 0


def test_safety_distance_formula():
    assert safety_distance(CFG, 0.0, 0.0) == CFG.d_min
    assert safety_distance(CFG, 20.0, 20.0) == pytest.approx(20.0 * CFG.t_brake)
    assert safety_distance(CFG, 20.0, 10.0) == pytest.approx(300 / (2 * CFG.a_brake) + 20.0)


def test_sim_rejects_bad_use():
    sim = ClosedLoopSim(make_scenario("braking", 0), CFG)
    with pytest.raises(ValueError, match="finite"):
        sim.step(math.nan)
    while not sim.done:
        sim.step(0.0)
    with pytest.raises(RuntimeError, match="finished"):
        sim.step(0.0)
    with pytest.raises(ValueError, match="substeps"):
        ClosedLoopSim(make_scenario("braking", 0), CFG, substeps=0)


def test_backend_pool_switch_and_failures():
    pool = BackendPool(CFG, "mpc", preload=("brake",), background=False)
    assert pool.built() == ("brake", "mpc") and pool.active()[0] == "mpc"
    assert pool.switch("brake") == ("mpc", "brake") and pool.active()[0] == "brake" and pool.switches == 1
    with pytest.raises(ValueError, match="valid planners: .*mpc"):
        pool.ensure("bogus")

    def broken(name, cfg):
        raise RuntimeError("no weights")

    with pytest.raises(ValueError, match="failed to load: RuntimeError: no weights"):
        BackendPool(CFG, "mpc", factory=broken)


def test_runtime_config_validation_names_the_field():
    with pytest.raises(ValueError, match="planner: unknown planner 'x'; valid planners"):
        PlannerRuntimeConfig(planner="x")
    with pytest.raises(ValueError, match="stale_lead_policy"):
        PlannerRuntimeConfig(stale_lead_policy="ignore")
    with pytest.raises(ValueError, match="max_input_age_s"):
        PlannerRuntimeConfig(max_input_age_s=-1.0)
    with pytest.raises(ValueError, match="mode"):
        PlayerConfig(mode="fast")
    with pytest.raises(ValueError, match="scenario: unknown scenario"):
        PlayerConfig(scenario="highway")
    assert PlayerConfig(scenario="cut_in_3").make(CFG).name == "cut_in_3"
    assert PlayerConfig(scenario="cut_in", seed=4).make(CFG).name == "cut_in_4"


def test_input_buffer_policies():
    x0 = np.array([0.0, 20.0, 0.0, 0.0])
    lead = np.tile([50.0, 20.0, 0.0], (CFG.horizon + 1, 1))
    buf = InputBuffer(CFG, PlannerRuntimeConfig())
    d = buf.decide(x0, 10, now_s=0.0)
    assert d.problem is not None and d.problem.lead is None and d.report["lead_input"] == "missing"
    assert d.report["speed_limit_input"] == "missing" and d.problem.speed_limit.v_max_1 == CFG.v_max
    buf.set_lead(lead, 0)
    buf.set_limit(SpeedLimit(25.0, 25.0), received_s=0.0)
    assert buf.ready_for(0) and not buf.ready_for(1)
    d = buf.decide(x0, int(0.2e9), now_s=0.1)
    assert d.report["lead_input"] == "ok" and d.problem.lead is not None
    assert d.report["lead_age_s"] == pytest.approx(0.2)
    d = buf.decide(x0, int(2e9), now_s=0.1)  # lead 2 s old > 0.5 s
    assert d.problem is None and "stale" in d.reason and d.report["lead_input"] == "stale"
    buf.runtime = PlannerRuntimeConfig(stale_lead_policy="drop")
    assert buf.decide(x0, int(2e9), 0.1).problem.lead is None
    buf.runtime = PlannerRuntimeConfig(stale_lead_policy="use")
    assert buf.decide(x0, int(2e9), 0.1).problem.lead is not None
    assert buf.decide(x0, 0, now_s=5.0).report["speed_limit_input"] == "stale"
    buf.set_lead(lead[:5], 0)
    with pytest.raises(ValueError, match="expected 31 points"):
        buf.decide(x0, 0, 0.0)


def test_control_at():
    U = np.arange(30.0)
    assert control_at(U, 0, int(0.4e9), 0.2) == 2.0
    assert control_at(U, 0, int(7e9), 0.2) is None and control_at(None, None, 0, 0.2) is None


def test_core_scenarios_and_sim_import_no_ros():
    code = ("import sys; import plannetx_ros.core.scenarios, plannetx_ros.core.sim, plannetx_ros.core.runtime; "
            "bad = [m for m in sys.modules if m.split('.')[0] in ('rclpy', 'rosbags', 'mcap', 'trajectory_msgs', "
            "'std_msgs', 'msg_adapters')]; print(bad); sys.exit(1 if bad else 0)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stdout + r.stderr


def test_backend_pool_ready_never_blocks_and_builds_in_the_background():
    import threading

    gate = threading.Event()
    calls = []

    def slow(name, cfg):
        calls.append(name)
        if name == "brake":
            assert gate.wait(10.0)
        if name == "mpc_casadi":
            raise RuntimeError("no ipopt")
        return make_planner(name, cfg)

    pool = BackendPool(CFG, "mpc", factory=slow)
    with pytest.raises(ValueError, match="unknown planner 'bogus'"):
        pool.ready("bogus")
    assert pool.ready("mpc")
    assert pool.ready("brake") is False          # returns at once, build running
    assert pool.ready("brake") is False and calls.count("brake") == 1
    gate.set()
    deadline = time.monotonic() + 10.0
    while not pool.ready("brake"):
        assert time.monotonic() < deadline
        time.sleep(0.01)
    assert pool.switch("brake") == ("mpc", "brake")
    assert pool.ready("mpc_casadi") is False
    deadline = time.monotonic() + 10.0
    while "mpc_casadi" not in pool.failed:
        assert time.monotonic() < deadline
        time.sleep(0.01)
    with pytest.raises(ValueError, match="failed to load: RuntimeError: no ipopt"):
        pool.ready("mpc_casadi")


# ------------------------------------------------------------------------------------------------ robustness
class Scripted:
    """A 'planner' whose first control per step comes from ``fn(k, problem)``; raises where fn raises."""

    name = "scripted"

    def __init__(self, fn) -> None:
        self.fn, self.config, self.k = fn, CFG, 0

    def plan(self, problem):
        self.k += 1
        u = self.fn(self.k - 1, problem)
        U = np.full(CFG.horizon, u)
        return Plan(dynamics.rollout(problem.x0, U, CFG.t_d), U,
                    PlanStatus(planner=self.name, success=True, solver_status="scripted", solve_time_s=1e-4))

    def reset(self):
        self.k = 0


def test_a_control_that_would_reverse_stops_the_ego_at_v0():
    sc = make_scenario("stop_and_go", 1)
    res = run_closed_loop(sc, ConstantSnap(-30.0), CFG)   # brakes ever harder: v would go negative
    assert res.count("v_negative") >= 1
    assert np.all(res.ego[:, 1] >= 0.0) and len(res.statuses) == sc.n_steps(CFG.t_d)
    k = next(e.k for e in res.events if e.kind == "v_negative")
    assert np.array_equal(res.ego[k, 1:], [0.0, 0.0, 0.0]) and res.ego[k, 0] >= res.ego[k - 1, 0]
    assert np.all(np.diff(res.ego[:, 0]) >= 0.0)           # never drives backwards
    assert res.summary()["v_negative"] == res.count("v_negative")


def test_planner_exceptions_and_non_finite_controls_brake_and_continue():
    def fn(k, problem):
        if k == 3:
            raise RuntimeError("solver exploded")
        return 0.0

    sc = make_scenario("braking", 2)
    res = run_closed_loop(sc, Scripted(fn), CFG)
    assert res.count("planner_error") == 1 and len(res.statuses) == sc.n_steps(CFG.t_d)
    st = res.statuses[3]
    assert not st.success and st.fallback_used and "RuntimeError: solver exploded" in st.message
    sim = ClosedLoopSim(sc, CFG)
    for _ in range(3):
        sim.step(0.0)
    assert res.controls[3] == pytest.approx(sim.braking_control())   # that step applied the braking control

    class NaNPlanner:
        name, config = "nan", CFG

        def plan(self, problem):
            class P:
                controls = np.full(CFG.horizon, np.nan)
                status = None
            return P()

        def reset(self):
            pass

    res = run_closed_loop(sc, NaNPlanner(), CFG)
    assert res.count("planner_error") == sc.n_steps(CFG.t_d) and np.all(np.isfinite(res.ego))
    assert "non-finite" in res.statuses[0].message


def test_cut_out_changes_the_lead_to_the_farther_car_or_none():
    seen = set()
    for seed in range(12):
        sc = make_scenario("cut_out", seed)
        lead = sc.cars[0]
        sim = ClosedLoopSim(sc, CFG)
        names = []
        while not sim.done:
            names.append(sim.observe().lead_name)
            sim.step(0.0 if sim.observe().gap > 60 else -5.0)
        k_out = int(math.ceil(lead.cut_out_time / CFG.t_d - 1e-9))
        assert all(n == "lead" for n in names[:k_out]), sc.name
        after = set(names[k_out:])
        assert "lead" not in after and after <= {"far", ""}, (sc.name, after)
        seen |= after
    assert seen == {"far", ""}   # both variants occur


def _recorded(t, s, v, lane):
    from plannetx_ros.core.scenarios import RecordedTrack

    t = np.asarray(t, float)
    return RecordedTrack(t=t, s=np.asarray(s, float), v=np.full(t.shape, v), a=np.zeros(t.shape),
                         in_ego_lane=np.asarray(lane, bool))


def test_recorded_cars_presence_lane_and_collision_classes():
    from plannetx_ros.core.scenarios import IdmParams, Scenario, TrafficCar

    t = np.arange(0.0, 6.01, 0.1)
    # the ego at 12 m/s; a car appearing at t = 1 s 80 m ahead, standing; a car entering the ego lane 16 m
    # ahead at t = 2 s at 5 m/s (hit at t ~ 4.3 s); a recorded follower at 14 m/s (reaches the ego's rear at
    # t = 3 s); an IDM car in the ego lane that has the standing car ahead.
    appear = _recorded(t[10:], np.full(t[10:].shape, 80.0), 0.0, np.ones(t[10:].shape, bool))
    cutter = _recorded(t, 30.0 + 5.0 * t, 5.0, t >= 2.0 - 1e-9)
    follower = _recorded(t, -15.0 + 14.0 * t, 14.0, np.ones(t.shape, bool))
    sc = Scenario("recorded_test", "test", 0, 5.0, (0.0, 12.0, 0.0, 0.0),
                  (TrafficCar("standing", 80.0, 0.0, track=appear), TrafficCar("cutter", 30.0, 5.0, lane="adjacent",
                                                                                track=cutter),
                   TrafficCar("follower", -15.0, 14.0, track=follower),
                   TrafficCar("idm", 60.0, 10.0, idm=IdmParams(v_des=15.0), obeys_speed_limit=False)),
                  SpeedLimit(30.0, 30.0), source="test")
    sim = ClosedLoopSim(sc, CFG)
    leads, idm_a = [], []
    while not sim.done:
        obs = sim.observe()
        leads.append(obs.lead_name)
        idm_a.append(sim._a[3])
        sim.step(0.0)
    res = sim.result()
    assert leads[0] == "idm" and "cutter" in leads          # the recorded car cuts in at 2 s and leads
    assert leads.index("cutter") == 10
    assert idm_a[4] == pytest.approx(sim.scenario.cars[3].idm.a_max * (1 - (10.0 / 15.0) ** 4), abs=0.3)
    assert min(idm_a) < -1.0                                  # the IDM car brakes for the recorded standing car
    classes = res.collisions_by_class()
    assert classes["cut_in"] == 1 and classes["from_behind"] == 1 and classes["front"] == 0
    first = {e.car: e.collision_class for e in res.events if e.kind == "collision"}
    assert first["follower"] == "from_behind" and first["cutter"] == "cut_in"
    assert np.isnan(res.lead_states).all(axis=1).sum() == 0 and res.safety_distances.shape == res.gaps.shape
    assert res.speed_limits[0] == 30.0


def test_front_collision_class_for_a_followed_lead():
    res = run_closed_loop(make_scenario("braking", 1), ConstantSnap(0.0), CFG)
    assert res.collisions_by_class() == {"front": 1, "cut_in": 0, "from_behind": 0}
    e = next(e for e in res.events if e.kind == "collision")
    assert e.car == "lead" and e.collision_class == "front"
