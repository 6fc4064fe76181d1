"""DirectExecutor (plannetx_ros/nodes/_executor.py): real rclpy nodes in a private Context and ROS domain.

What a node sees must be what rclpy's SingleThreadedExecutor gives it: every message in order,
timers, parameter services and clients, coroutine callbacks that await, exceptions raised from
spin_once, spin_until_future_complete, shutdown. Plus the planner node spun by it end to end, and
the latency floor relay and `bench ros --floor` across processes.
"""
from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rcl_interfaces.msg import SetParametersResult  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402
from rclpy.task import Future  # noqa: E402
from std_msgs.msg import Float64MultiArray, Int64  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

import msg_adapters as ma  # noqa: E402
from msg_adapters.topics import interface_qos  # noqa: E402
from plannetx_ros.commands._ros_client import RosClient  # noqa: E402
from plannetx_ros.core.config import OcpConfig  # noqa: E402
from plannetx_ros.core.prediction import predict_lead  # noqa: E402
from plannetx_ros.nodes._executor import DirectExecutor  # noqa: E402

CFG = OcpConfig()
CLI = [str(Path(sys.executable).parent / "plannetx-ros")]


def _spin_until(ex, cond, timeout=20.0):
    end = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < end, "condition not met in time"
        ex.spin_once(timeout_sec=0.05)


@pytest.fixture
def executor(ros_ctx):
    ex = DirectExecutor(context=ros_ctx)
    yield ex
    ex.shutdown()


def test_messages_arrive_in_order_and_timers_fire(ros_ctx, executor):
    node = Node("direct_pubsub", context=ros_ctx)
    executor.add_node(node)
    got, ticks = [], []
    node.create_subscription(Int64, "numbers", lambda m: got.append(m.data), 1000)
    pub = node.create_publisher(Int64, "numbers", 1000)
    node.create_timer(0.01, lambda: ticks.append(time.monotonic()))
    _spin_until(executor, lambda: pub.get_subscription_count() > 0)
    for i in range(200):
        pub.publish(Int64(data=i))
    _spin_until(executor, lambda: len(got) == 200 and len(ticks) >= 5)
    assert got == list(range(200))


def test_parameter_services_and_clients(ros_ctx, executor):
    target = Node("direct_target", context=ros_ctx)
    target.declare_parameter("mode", "a")
    target.add_on_set_parameters_callback(
        lambda ps: SetParametersResult(successful=all(p.value in ("a", "b") for p in ps), reason="mode must be a or b"))
    caller = Node("direct_caller", context=ros_ctx)
    for n in (target, caller):
        executor.add_node(n)
    client = AsyncParameterClient(caller, "direct_target")
    end = time.monotonic() + 20.0
    while not client.services_are_ready() and time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    assert client.services_are_ready()
    ok = client.set_parameters([Parameter("mode", Parameter.Type.STRING, "b")])
    executor.spin_until_future_complete(ok, timeout_sec=20.0)
    assert ok.done() and ok.result().results[0].successful
    assert target.get_parameter("mode").value == "b"
    bad = client.set_parameters([Parameter("mode", Parameter.Type.STRING, "c")])
    executor.spin_until_future_complete(bad, timeout_sec=20.0)
    assert not bad.result().results[0].successful and "a or b" in bad.result().results[0].reason


def test_coroutine_callbacks_that_await_complete(ros_ctx, executor):
    node = Node("direct_async", context=ros_ctx)
    executor.add_node(node)
    gate: Future = Future(executor=executor)
    done = []

    async def on_msg(msg):
        value = await gate  # suspends: the rest runs once the gate opens
        done.append((msg.data, value))

    node.create_subscription(Int64, "gated", on_msg, 10)
    pub = node.create_publisher(Int64, "gated", 10)
    _spin_until(executor, lambda: pub.get_subscription_count() > 0)
    pub.publish(Int64(data=7))
    node.create_timer(0.05, lambda: None if gate.done() else gate.set_result("open"))
    _spin_until(executor, lambda: done == [(7, "open")])
    task = executor.create_task(lambda: 42)
    executor.spin_until_future_complete(task, timeout_sec=10.0)
    assert task.result() == 42


def test_callback_exception_propagates_and_shutdown_ends_spin(ros_ctx, executor):
    node = Node("direct_raise", context=ros_ctx)
    executor.add_node(node)

    def boom():
        raise RuntimeError("from a timer callback")

    timer = node.create_timer(0.01, boom)
    with pytest.raises(RuntimeError, match="from a timer callback"):
        for _ in range(200):
            executor.spin_once(timeout_sec=0.05)
    timer.cancel()
    node.create_timer(0.02, lambda: executor.shutdown(timeout_sec=0.0))
    t0 = time.monotonic()
    executor.spin()  # returns once the timer shut the executor down
    assert time.monotonic() - t0 < 10.0


def test_planner_node_answers_each_ego_state_and_switches(ros_ctx, executor):
    from plannetx_ros.nodes.planner import PlannerNode

    planner = PlannerNode(context=ros_ctx, parameter_overrides=[
        Parameter("preload_planners", Parameter.Type.STRING_ARRAY, ["mpc", "brake"])])
    tester = Node("tester", namespace="/plannetx", context=ros_ctx)
    for n in (planner, tester):
        executor.add_node(n)
    q = interface_qos(100)
    plans, status = {}, {}
    tester.create_subscription(JointTrajectory, "planner/plan", lambda m: plans.setdefault(ma.msg_stamp_ns(m), m), q)

    def on_status(m):
        v, stamp = ma.msg_to_status(m)
        if v.get("event") == "plan":
            status[stamp] = v

    tester.create_subscription(DiagnosticArray, "planner/status", on_status, q)
    pub_ego = tester.create_publisher(JointTrajectory, "scenario/ego_state", q)
    pub_lead = tester.create_publisher(JointTrajectory, "scenario/lead_prediction", q)
    pub_lim = tester.create_publisher(Float64MultiArray, "scenario/speed_limit", q)
    _spin_until(executor, lambda: pub_ego.get_subscription_count() > 0 and pub_lead.get_subscription_count() > 0)
    client = AsyncParameterClient(tester, "/plannetx/planner")
    stamps = [1_000_000_000 + 200_000_000 * k for k in range(6)]
    for k, stamp in enumerate(stamps):
        if k == 3:
            fut = client.set_parameters([Parameter("planner", Parameter.Type.STRING, "brake")])
            executor.spin_until_future_complete(fut, timeout_sec=20.0)
            assert fut.result().results[0].successful
        lead = predict_lead(40.0 + 4.0 * k, 15.0, 0.0, CFG.horizon, CFG.t_d, CFG.t_acc)
        pub_lead.publish(ma.lead_to_msg(lead, stamp, CFG.t_d))
        pub_lim.publish(ma.speed_limit_to_msg((20.0, 20.0, float("inf"))))
        pub_ego.publish(ma.state_to_msg(np.array([4.0 * k, 15.0, 0.0, 0.0]), stamp))
        _spin_until(executor, lambda s=stamp: s in plans and s in status)
    assert [status[s]["backend"] for s in stamps] == ["mpc"] * 3 + ["brake"] * 3
    assert all(len(plans[s].points) == CFG.horizon + 1 for s in stamps)
    assert all(status[s]["lead_input"] == "ok" and status[s]["success"] == "true" for s in stamps[:3])


def _wait_exit(proc, timeout):
    try:
        return proc.wait(timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.wait()


@pytest.mark.parametrize("executor_name", ["direct", "single"])
def test_floor_relay_in_its_namespace_answers_with_the_stamp(domain_id, ros_env, executor_name):
    relay = subprocess.Popen([sys.executable, "-m", "plannetx_ros.commands._relay", "--namespace", "/floor_test",
                              "--executor", executor_name], env=ros_env, stdout=subprocess.PIPE,
                             stderr=subprocess.STDOUT, text=True)
    client = RosClient(domain_id, "floor_ns_tester")
    plans, status = {}, {}
    q = interface_qos(10)
    sub_plan = client.node.create_subscription(JointTrajectory, "/floor_test/planner/plan",
                                               lambda m: plans.setdefault(ma.msg_stamp_ns(m), m), q)
    sub_status = client.node.create_subscription(
        DiagnosticArray, "/floor_test/planner/status",
        lambda m: status.setdefault(ma.msg_to_status(m)[1], ma.msg_to_status(m)[0]), q)
    pubs = [client.node.create_publisher(JointTrajectory, "/floor_test/scenario/lead_prediction", q),
            client.node.create_publisher(Float64MultiArray, "/floor_test/scenario/speed_limit", q),
            client.node.create_publisher(JointTrajectory, "/floor_test/scenario/ego_state", q)]
    planner_side = client.node.create_publisher(JointTrajectory, "/plannetx/scenario/ego_state", q)
    try:
        assert client.spin_until(lambda: all(p.get_subscription_count() > 0 for p in pubs)
                                 and sub_plan.get_publisher_count() > 0 and sub_status.get_publisher_count() > 0,
                                 timeout=60.0), "relay did not connect"
        assert planner_side.get_subscription_count() == 0  # off the planner's topics
        stamps = [2_000_000_000 + 20_000_000 * i for i in range(5)]
        for st in stamps:
            pubs[2].publish(ma.state_to_msg(np.array([0.0, 10.0, 0.0, 0.0]), st))
            assert client.spin_until(lambda st=st: st in plans and st in status, timeout=20.0), f"no answer to {st}"
        assert all(len(plans[st].points) == CFG.horizon + 1 for st in stamps)
        assert all(status[st]["event"] == "plan" and float(status[st]["solve_time_s"]) == 0.0 for st in stamps)
    finally:
        client.close()
        relay.send_signal(2)
        _wait_exit(relay, 20)


@pytest.mark.slow
def test_bench_ros_floor_reports_added_latency_per_backend(tmp_path, ros_env):
    out = tmp_path / "latency.json"
    proc = subprocess.run(CLI + ["bench", "ros", "--floor", "--count", "5",
                           "--warmup", "2", "--planners", "brake", "--domain-id", ros_env["ROS_DOMAIN_ID"],
                           "--json", str(out)], env=ros_env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    res = json.loads(out.read_text())
    brake = res["brake"]
    assert brake["n"] == 5 and brake["lost"] == 0 and brake["floor"]["n"] == 5 and brake["floor"]["lost"] == 0
    assert brake["added_median_ms"] == pytest.approx(brake["overhead_median_ms"] - brake["floor"]["latency_median_ms"])
    assert brake["added_p99_ms"] == pytest.approx(brake["overhead_p99_ms"] - brake["floor"]["latency_p99_ms"])
    assert isinstance(res["target_met"], bool) and "added latency over the relay" in proc.stdout
    bad = subprocess.run(CLI + ["bench", "ros", "--planners", "nope",
                          "--domain-id", ros_env["ROS_DOMAIN_ID"]], env=ros_env, capture_output=True, text=True,
                         timeout=120)
    assert bad.returncode != 0 and "Traceback" not in bad.stderr and "unknown planner 'nope'" in bad.stderr
