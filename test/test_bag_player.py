"""The bag_player node in-process (private Context): start offset, rate, loop, topic selection, /clock
from the bag, recorded QoS; bad input in one line."""
from __future__ import annotations

import subprocess
import sys
import time

import pytest

pytest.importorskip("rclpy")
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import HistoryPolicy, ReliabilityPolicy  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

import msg_adapters as ma  # noqa: E402
from msg_adapters.topics import CLOCK, EGO_STATE_TOPIC, JOINT_TRAJECTORY, SPEED_LIMIT_TOPIC, interface_qos  # noqa: E402
from plannetx_ros.nodes.bag_player import BagPlayerNode  # noqa: E402
from plannetx_ros.offline.bagfile import BagWriter, qos_dict  # noqa: E402
from plannetx_ros.offline.cdr import to_cdr  # noqa: E402

T0 = 5_000_000_000


def _bag(path, n=20, dt_ns=100_000_000):
    with BagWriter(path) as w:
        w.add_topic(EGO_STATE_TOPIC, JOINT_TRAJECTORY, [qos_dict(reliability="best_effort", depth=3)])
        w.add_topic(SPEED_LIMIT_TOPIC, "std_msgs/msg/Float64MultiArray")
        for k in range(n):
            w.write(EGO_STATE_TOPIC, T0 + k * dt_ns, to_cdr(ma.state_to_msg([float(k), 1.0, 0.0, 0.0], k * dt_ns),
                                                           JOINT_TRAJECTORY))
    return path


def _play(ros_ctx, bag, until, timeout=60.0, **params):
    node = BagPlayerNode(context=ros_ctx, parameter_overrides=[Parameter("bag", value=str(bag))]
                         + [Parameter(k, value=v) for k, v in params.items()])
    sub = Node("tester", context=ros_ctx)
    got: list = []
    clock: list = []
    sub.create_subscription(JointTrajectory, EGO_STATE_TOPIC, lambda m: got.append(ma.msg_to_state(m)[0][0]),
                            _best_effort())
    sub.create_subscription(Clock, CLOCK, lambda m: clock.append(ma.clock_to_ns(m)), interface_qos(100))
    ex = SingleThreadedExecutor(context=ros_ctx)
    ex.add_node(node)
    ex.add_node(sub)
    t0 = time.monotonic()
    t_first = None
    try:
        while not until(node, got) and time.monotonic() - t0 < timeout:
            wait = node.step()
            if t_first is None and node.started:
                t_first = time.monotonic()
            ex.spin_once(timeout_sec=min(max(wait, 0.0), 0.02))
        end = time.monotonic() + 2.0
        while time.monotonic() < end and not node.finished and not node.config.loop:  # let deliveries land
            node.step()
            ex.spin_once(timeout_sec=0.02)
        return node, got, clock, (time.monotonic() - (t_first or t0))
    finally:
        ex.shutdown()
        node.destroy_node()
        sub.destroy_node()


def _best_effort():
    q = interface_qos(100)
    q.reliability = ReliabilityPolicy.BEST_EFFORT
    return q


def test_player_start_offset_rate_and_recorded_qos(ros_ctx, tmp_path):
    bag = _bag(tmp_path / "b")
    node, got, _, wall = _play(ros_ctx, bag, lambda n, g: n.finished, rate=4.0, start_offset_s=0.5,
                               wait_for_subscribers=1, topics=[EGO_STATE_TOPIC])
    assert list(node.pubs) == [EGO_STATE_TOPIC]  # the selection; the speed limit topic is not played
    assert node.pubs[EGO_STATE_TOPIC].qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
    assert node.pubs[EGO_STATE_TOPIC].qos_profile.depth == 3
    assert node.published[EGO_STATE_TOPIC] == 15  # k = 5..19 (the first 0.5 s skipped)
    assert got == [float(k) for k in range(5, 20)]
    assert wall >= 1.4 / 4.0 * 0.95  # 1.4 s recorded at rate 4: never faster than the schedule


def test_player_loops_and_publishes_the_bag_time_on_clock(ros_ctx, tmp_path):
    bag = _bag(tmp_path / "b", n=5)
    node, got, clock, _ = _play(ros_ctx, bag, lambda n, g: n.loops >= 2 and len(g) >= 12, rate=2.0, loop=True,
                                clock_hz=50.0, wait_for_subscribers=1, topics=[EGO_STATE_TOPIC])
    assert node.loops >= 2 and got[:10] == [0.0, 1.0, 2.0, 3.0, 4.0] * 2
    assert clock and all(T0 <= c <= T0 + 500_000_000 for c in clock)  # the recorded log time being played


def test_bag_player_console_script_rejects_bad_input_in_one_line(tmp_path, ros_env):
    for params in ([f"bag:={tmp_path / 'missing'}"], [f"bag:={_bag(tmp_path / 'b')}", "start_offset_s:=99.0"],
                   [f"bag:={tmp_path / 'b'}", "topics:=['/nope']"]):
        args = [x for p in params for x in ("-p", p)]
        out = subprocess.run([sys.executable, "-m", "plannetx_ros.nodes.bag_player", "--ros-args", *args],
                             env=ros_env, capture_output=True, text=True, timeout=120)
        assert out.returncode == 2 and "invalid configuration" in out.stderr and "Traceback" not in out.stderr, \
            out.stderr


def test_player_takes_history_and_depth_from_the_interface_qos_when_the_bag_has_none(ros_ctx, tmp_path):
    # what the logger and rosbag2 record from the graph: history unknown, depth 0 (discovery carries neither)
    with BagWriter(tmp_path / "g") as w:
        w.add_topic(EGO_STATE_TOPIC, JOINT_TRAJECTORY, [qos_dict(history="unknown", depth=0)])
        for k in range(3):
            w.write(EGO_STATE_TOPIC, T0 + k * 100_000_000,
                    to_cdr(ma.state_to_msg([float(k), 1.0, 0.0, 0.0], k * 100_000_000), JOINT_TRAJECTORY))
    node, got, _, _ = _play(ros_ctx, tmp_path / "g", lambda n, g: n.finished, wait_for_subscribers=1,
                            topics=[EGO_STATE_TOPIC])
    qos = node.pubs[EGO_STATE_TOPIC].qos_profile
    assert (qos.history, qos.depth, qos.reliability) == (HistoryPolicy.KEEP_LAST, interface_qos().depth,
                                                         ReliabilityPolicy.RELIABLE)
    assert got == [0.0, 1.0, 2.0]


def test_player_waits_until_a_live_logger_sees_the_played_topics_and_the_planner(ros_ctx, tmp_path):
    # A stand-in for the logger's latched status and a plan publisher (the planner's role): the player
    # starts only once the logger reports a matched publisher on the played topic and on planner/plan.
    from diagnostic_msgs.msg import DiagnosticArray

    from msg_adapters.topics import LOGGER_STATUS_TOPIC, PLAN_TOPIC, logger_status_qos

    bag = _bag(tmp_path / "b", n=3)
    node = BagPlayerNode(context=ros_ctx, parameter_overrides=[
        Parameter("bag", value=str(bag)), Parameter("topics", value=[EGO_STATE_TOPIC]),
        Parameter("wait_for_subscribers", value=1), Parameter("wait_for_plans", value=False)])
    other = Node("stand_in", context=ros_ctx)
    other.create_subscription(JointTrajectory, EGO_STATE_TOPIC, lambda m: None, _best_effort())
    other.create_publisher(JointTrajectory, PLAN_TOPIC, interface_qos())
    status = other.create_publisher(DiagnosticArray, LOGGER_STATUS_TOPIC, logger_status_qos())
    ex = SingleThreadedExecutor(context=ros_ctx)
    ex.add_node(node)
    ex.add_node(other)

    def report(connected):
        status.publish(ma.diagnostic_msg(ma.LOGGER_STATUS_NAME, 0, 0, "", {
            f"count:{EGO_STATE_TOPIC}": 0, f"count:{PLAN_TOPIC}": 0, "connected_topics": ",".join(connected)}))

    def spin_until(cond, timeout=30.0):
        end = time.monotonic() + timeout
        while not cond() and time.monotonic() < end:
            node.step()
            ex.spin_once(timeout_sec=0.01)
        return cond()

    try:
        report([])
        assert spin_until(lambda: node.logger_unconnected() == [EGO_STATE_TOPIC, PLAN_TOPIC])
        node.step()
        assert not node.started
        report([EGO_STATE_TOPIC])
        assert spin_until(lambda: node.logger_unconnected() == [PLAN_TOPIC])
        node.step()
        assert not node.started
        report([EGO_STATE_TOPIC, PLAN_TOPIC])
        assert spin_until(lambda: node.started)
        assert node.logger_unconnected() == []
    finally:
        ex.shutdown()
        node.destroy_node()
        other.destroy_node()
