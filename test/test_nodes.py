"""In-process node tests: real rclpy nodes in a private Context and ROS domain per test."""
from __future__ import annotations

import math
import time

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

import msg_adapters as ma  # noqa: E402
from msg_adapters.topics import interface_qos  # noqa: E402
from plannetx_ros.core.config import OcpConfig  # noqa: E402
from plannetx_ros.core.planners import make_planner  # noqa: E402
from plannetx_ros.core.prediction import predict_lead  # noqa: E402
from plannetx_ros.core.scenarios import make_scenario  # noqa: E402
from plannetx_ros.core.sim import run_closed_loop  # noqa: E402
from plannetx_ros.core.types import PlanningProblem  # noqa: E402

CFG = OcpConfig()
N, TD = CFG.horizon, CFG.t_d
PRELOAD = Parameter("preload_planners", Parameter.Type.STRING_ARRAY, ["mpc", "brake"])


class Harness:
    """A test node that talks to the nodes under test; everything spun by one executor."""

    def __init__(self, ctx, *nodes):
        self.node = Node("tester", namespace="/plannetx", context=ctx)
        # single-threaded, as the planner node runs: rclpy's MultiThreadedExecutor.spin_once made each
        # lockstep step take ~0.35 s here (13 s for a 38-step scenario vs 0.12 s)
        self.ex = SingleThreadedExecutor(context=ctx)
        for n in (self.node, *nodes):
            self.ex.add_node(n)
        self.nodes = nodes
        q = interface_qos(100)
        self.plans, self.controls, self.status = [], [], []
        self.node.create_subscription(JointTrajectory, "planner/plan", self.plans.append, q)
        self.node.create_subscription(JointTrajectory, "planner/controls", self.controls.append, q)
        self.node.create_subscription(DiagnosticArray, "planner/status",
                                      lambda m: self.status.append(ma.msg_to_status(m)), q)
        self.pub_ego = self.node.create_publisher(JointTrajectory, "scenario/ego_state", q)
        self.pub_lead = self.node.create_publisher(JointTrajectory, "scenario/lead_prediction", q)
        self.pub_limit = self.node.create_publisher(Float64MultiArray, "scenario/speed_limit", q)

    def spin_until(self, cond, timeout=10.0):
        end = time.monotonic() + timeout
        while not cond():
            assert time.monotonic() < end, "condition not met in time"
            self.ex.spin_once(timeout_sec=0.05)

    def connected(self, planner_node):
        self.spin_until(lambda: self.pub_ego.get_subscription_count() >= 1
                        and self.pub_lead.get_subscription_count() >= 1
                        and self.pub_limit.get_subscription_count() >= 1
                        and planner_node.pub_plan.get_subscription_count() >= 1
                        and planner_node.pub_status.get_subscription_count() >= 1)

    def step(self, x0, stamp, lead=None, limit=(30.0, 30.0, math.inf), with_lead=True):
        if with_lead:
            self.pub_lead.publish(ma.lead_to_msg(lead, stamp, TD))
        self.pub_limit.publish(ma.speed_limit_to_msg(limit))
        self.pub_ego.publish(ma.state_to_msg(x0, stamp))

    def plan_events(self):
        return [v for v, _ in self.status if v["event"] == "plan"]

    def close(self):
        self.ex.shutdown()
        for n in (*self.nodes, self.node):
            n.destroy_node()


@pytest.fixture
def planner_node(ros_ctx):
    from plannetx_ros.nodes.planner import PlannerNode
    node = PlannerNode(context=ros_ctx, parameter_overrides=[PRELOAD])
    node.pool.wait_preloaded(30.0)
    h = Harness(ros_ctx, node)
    h.connected(node)
    yield node, h
    h.close()


def test_plans_every_ego_state_with_its_stamp_and_the_mpc_answer(planner_node):
    node, h = planner_node
    lead = predict_lead(45.0, 18.0, -1.0, N, TD, CFG.t_acc)
    x0 = np.array([0.0, 22.0, 0.5, 0.0])
    h.step(x0, 1_000_000_000, lead, (30.0, 20.0, 60.0))
    h.spin_until(lambda: len(h.plans) == 1 and len(h.controls) == 1 and len(h.plan_events()) == 1)
    X, stamp = ma.msg_to_plan_states(h.plans[0])
    U, cstamp = ma.msg_to_controls(h.controls[0])
    assert stamp == cstamp == 1_000_000_000 and X.shape == (N + 1, 4) and U.shape == (N,)
    ref = make_planner("mpc", CFG).plan(PlanningProblem(x0, lead, (30.0, 20.0, 60.0)))
    assert np.allclose(X, ref.states, atol=1e-6) and np.allclose(U, ref.controls, atol=1e-5)
    st = h.plan_events()[0]
    assert st["planner"] == "mpc" and st["backend"] == "mpc" and st["lead_input"] == "ok"
    assert st["speed_limit_input"] == "ok" and float(st["lead_age_s"]) == 0.0 and st["invalid_inputs"] == "0"
    assert float(st["solve_time_s"]) > 0 and int(st["iterations"]) > 0
    assert node.leads_fast == 1  # the lead came in through the raw-CDR fast path


def test_invalid_inputs_are_counted_reported_and_never_planned_on(planner_node):
    node, h = planner_node
    bad = ma.state_to_msg([0.0, 10.0, 0.0, 0.0], 5)
    bad.points[0].velocities = [math.nan]
    h.pub_ego.publish(bad)
    bad_lead = ma.lead_to_msg(np.ones((5, 3)), 5, TD)
    h.pub_lead.publish(bad_lead)
    h.pub_limit.publish(Float64MultiArray(data=[30.0, 20.0]))
    h.spin_until(lambda: node.invalid_inputs == 3 and len(h.status) == 3)
    assert h.plans == [] and all(v["event"] == "invalid_input" for v, _ in h.status)
    reasons = " | ".join(v["status_message"] for v, _ in h.status)
    assert "NaN" in reasons and "expected 31 points" in reasons and "expected 3 values" in reasons
    h.step(np.array([0.0, 10.0, 0.0, 0.0]), 10, predict_lead(50.0, 10.0, 0.0, N, TD, CFG.t_acc))
    h.spin_until(lambda: len(h.plan_events()) == 1)
    assert h.plan_events()[0]["invalid_inputs"] == "3" and h.plan_events()[0]["last_invalid"] == node.last_invalid != ""
    for msg in h.plans:
        assert np.all(np.isfinite(ma.msg_to_plan_states(msg)[0]))


def test_runtime_swap_validated_applied_and_reported(planner_node):
    node, h = planner_node
    client = AsyncParameterClient(h.node, "/plannetx/planner")
    assert client.wait_for_services(timeout_sec=10.0)

    def set_planner(name):
        fut = client.set_parameters([Parameter("planner", Parameter.Type.STRING, name)])
        h.spin_until(fut.done)
        return fut.result().results[0]

    r = set_planner("bogus")
    assert not r.successful and "unknown planner 'bogus'" in r.reason and "mpc" in r.reason and "brake" in r.reason
    assert node.get_parameter("planner").value == "mpc" and node.pool.active()[0] == "mpc"
    x0 = np.array([0.0, 15.0, 0.0, 0.0])
    h.step(x0, 100, None)
    h.spin_until(lambda: len(h.plan_events()) == 1)
    assert set_planner("brake").successful
    assert node.get_parameter("planner").value == "brake"
    h.step(x0, 200, None)
    h.spin_until(lambda: len(h.plan_events()) == 2)
    ev = h.plan_events()
    assert ev[0]["backend"] == "mpc" and ev[1]["backend"] == ev[1]["planner"] == "brake"
    assert ev[1]["switches"] == "1" and ev[1]["last_switch"] == "mpc->brake"
    assert any(v["event"] == "switch" for v, _ in h.status)
    r = client.set_parameters([Parameter("max_input_age_s", Parameter.Type.DOUBLE, -1.0)])
    h.spin_until(r.done)
    assert not r.result().results[0].successful


def test_stale_and_missing_lead_handling(planner_node):
    node, h = planner_node
    x0 = np.array([0.0, 20.0, 0.0, 0.0])
    h.step(x0, 0, with_lead=False)  # no lead ever received: free road (missing_lead_policy)
    h.spin_until(lambda: len(h.plan_events()) == 1)
    assert h.plan_events()[0]["lead_input"] == "missing"
    lead = predict_lead(40.0, 20.0, 0.0, N, TD, CFG.t_acc)
    h.pub_lead.publish(ma.lead_to_msg(lead, 1_000_000_000, TD))
    h.spin_until(lambda: node.inputs.lead_stamp == 1_000_000_000)
    h.pub_ego.publish(ma.state_to_msg(x0, 3_000_000_000))  # lead 2 s old > max_input_age_s 0.5
    h.spin_until(lambda: len(h.plan_events()) == 2)
    st = h.plan_events()[1]
    assert st["lead_input"] == "stale" and st["success"] == "false" and "stale" in st["message"]
    assert float(st["lead_age_s"]) == pytest.approx(2.0)
    U, _ = ma.msg_to_controls(h.controls[-1])
    assert np.array_equal(U, make_planner("brake", CFG).plan(PlanningProblem(x0)).controls)


def test_lockstep_player_and_planner_reproduce_the_ros_free_closed_loop(ros_ctx):
    from plannetx_ros.nodes.planner import PlannerNode
    from plannetx_ros.nodes.scenario_player import ScenarioPlayerNode
    planner = PlannerNode(context=ros_ctx, parameter_overrides=[PRELOAD])
    player = ScenarioPlayerNode(context=ros_ctx, parameter_overrides=[Parameter("scenario", value="cut_in_2")])
    h = Harness(ros_ctx, planner, player)
    try:
        h.spin_until(lambda: player.finished, timeout=60.0)
        ref = run_closed_loop(make_scenario("cut_in", 2), make_planner("mpc", CFG))
        got = player.sim.result()
        assert player.timeouts == 0 and got.controls.shape == ref.controls.shape
        assert np.array_equal(got.controls, ref.controls) and np.array_equal(got.ego, ref.ego)
        h.spin_until(lambda: len(h.plans) >= ref.controls.shape[0] + 1, timeout=10.0)  # the last one may trail
        assert len(h.plans) == ref.controls.shape[0] + 1  # + the plan of the final state
    finally:
        h.close()


def test_player_reports_plan_timeouts_and_finishes_without_a_planner(ros_ctx):
    from plannetx_ros.nodes.scenario_player import ScenarioPlayerNode
    player = ScenarioPlayerNode(context=ros_ctx, parameter_overrides=[
        Parameter("scenario", value="braking_0"), Parameter("plan_timeout_s", value=0.02),
        Parameter("plan_retries", value=1), Parameter("wait_for_subscribers", value=0)])
    h = Harness(ros_ctx, player)
    status = []
    h.node.create_subscription(DiagnosticArray, "scenario/status",
                               lambda m: status.append(ma.msg_to_status(m, ma.PLAYER_STATUS_NAME)[0]),
                               interface_qos(100))
    try:
        h.spin_until(lambda: player.finished, timeout=60.0)
        n = player.sim.n_steps
        assert player.no_plan_steps == n and player.timeouts == 2 * n + 2
        h.spin_until(lambda: status and status[-1]["done"] == "true")
        assert int(status[-1]["timeouts"]) == 2 * n and status[-1]["level"] == "1"
        assert "plan_timeout" in status[-1]["last_event"]
    finally:
        h.close()


def test_logger_records_raw_messages_read_back_with_rosbags(ros_ctx, tmp_path):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    from plannetx_ros.nodes.mcap_logger import McapLoggerNode
    out = tmp_path / "bag"
    logger = McapLoggerNode(context=ros_ctx, parameter_overrides=[
        Parameter("output", value=str(out)),
        Parameter("topics", value=["scenario/ego_state", "scenario/speed_limit", "planner/plan"])])
    h = Harness(ros_ctx, logger)
    try:
        h.spin_until(lambda: len(logger._connected) == 2)  # ego_state + speed_limit have a publisher
        for k in range(50):
            h.pub_ego.publish(ma.state_to_msg([float(k), 10.0, 0.0, 0.0], k * 200_000_000))
        h.pub_limit.publish(ma.speed_limit_to_msg((30.0, 20.0, math.inf)))
        h.spin_until(lambda: logger.total() == 51)
    finally:
        logger.close()
        h.close()
    assert (out / "metadata.yaml").exists() and list(out.glob("*.mcap"))
    with AnyReader([out], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as r:
        topics = {c.topic: c.msgtype for c in r.connections}
        msgs = [(c.topic, r.deserialize(raw, c.msgtype)) for c, _, raw in r.messages()]
    assert topics["/plannetx/planner/plan"] == "trajectory_msgs/msg/JointTrajectory"
    ego = [ma.msg_to_state(m) for t, m in msgs if t == "/plannetx/scenario/ego_state"]
    assert [x[0] for x, _ in ego] == list(range(50)) and [s for _, s in ego] == [k * 200_000_000 for k in range(50)]
    lim = [ma.msg_to_speed_limit(m) for t, m in msgs if t == "/plannetx/scenario/speed_limit"]
    assert len(lim) == 1 and lim[0].s_change == math.inf


def test_node_configuration_errors_name_the_field(ros_ctx):
    from plannetx_ros.nodes.planner import PlannerNode
    from plannetx_ros.nodes.scenario_player import ScenarioPlayerNode
    with pytest.raises(ValueError, match="planner: unknown planner 'nope'; valid planners"):
        PlannerNode(context=ros_ctx, parameter_overrides=[Parameter("planner", value="nope")])
    with pytest.raises(ValueError, match="mode"):
        ScenarioPlayerNode(context=ros_ctx, parameter_overrides=[Parameter("mode", value="turbo")])
