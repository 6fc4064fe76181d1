"""Bags from the logger process: complete after SIGINT/SIGTERM; lockstep runs are deterministic."""
from __future__ import annotations

import re
import signal

import pytest

pytest.importorskip("rclpy")
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from rosbags.highlevel import AnyReader  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

import msg_adapters as ma  # noqa: E402
from msg_adapters.topics import interface_qos  # noqa: E402
from plannetx_ros.commands._ros_client import RosClient  # noqa: E402
from plannetx_ros.commands.launch import NodeGroup, run_loop  # noqa: E402

TS = get_typestore(Stores.ROS2_JAZZY)


def _read(bag, topics=None):
    with AnyReader([bag], default_typestore=TS) as r:
        conns = [c for c in r.connections if topics is None or c.topic in topics]
        return [(c.topic, raw, r.deserialize(raw, c.msgtype)) for c, _, raw in r.messages(connections=conns)]


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_logger_killed_mid_run_leaves_a_complete_readable_bag(sig, domain_id, ros_env, tmp_path, monkeypatch):
    for k, v in ros_env.items():
        monkeypatch.setenv(k, v)
    bag = tmp_path / "bag"
    group = NodeGroup(domain_id, log_dir=tmp_path / "logs")
    client = RosClient(domain_id, "pub")
    logger_status = {}
    latched = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    client.node.create_subscription(DiagnosticArray, "/plannetx/mcap_logger/status",
                                    lambda m: logger_status.update(ma.msg_to_status(m, ma.LOGGER_STATUS_NAME)[0]),
                                    latched)
    pub = client.node.create_publisher(JointTrajectory, "/plannetx/scenario/ego_state", interface_qos(1000))
    sent = 0
    try:
        proc = group.start("mcap_logger",
                           {"output": str(bag), "topics": ["scenario/ego_state"], "status_period_s": 0.1})
        assert client.spin_until(lambda: logger_status.get("connected") == "1", timeout=60.0)
        while int(logger_status.get("received", 0)) < 100:  # keep publishing while the logger is killed
            pub.publish(ma.state_to_msg([float(sent), 10.0, 0.0, 0.0], sent))
            sent += 1
            client.executor.spin_once(timeout_sec=0.002)
            assert sent < 100_000
        proc.send_signal(sig)
        for _ in range(200):
            pub.publish(ma.state_to_msg([float(sent), 10.0, 0.0, 0.0], sent))
            sent += 1
        assert proc.wait(30) == 0
    finally:
        group.stop()
        client.close()
    log = (tmp_path / "logs" / "mcap_logger.log").read_text()
    m = re.search(r"closed bag .*: (\d+) messages", log)
    assert m, log
    msgs = _read(bag)
    assert len(msgs) == int(m.group(1)) >= 100  # everything it received is in the bag
    s = [ma.msg_to_state(msg)[0][0] for _, _, msg in msgs]
    assert s == [float(i) for i in range(len(s))]  # in order, no gap


def test_same_lockstep_scenario_twice_gives_identical_plans_in_the_bags(domain_id, ros_env, tmp_path, monkeypatch):
    for k, v in ros_env.items():
        monkeypatch.setenv(k, v)
    topics = ["/plannetx/planner/plan", "/plannetx/planner/controls", "/plannetx/scenario/ego_state"]
    runs = []
    for i in range(2):
        bag = tmp_path / f"run{i}"
        # determinism is defined without lockstep timeouts: a loaded machine must not trigger a
        # re-publication (which adds an ego_state message), so the per-try wait is generous
        rcs = run_loop(domain_id, "cut_in_2", 0, "mpc", bag, preload=["mpc"], log_dir=tmp_path / f"logs{i}",
                       timeout=120.0, extra={"scenario_player": {"plan_timeout_s": 30.0}})
        assert all(rc == 0 for rc in rcs.values()), rcs
        runs.append({t: [raw for topic, raw, _ in _read(bag, [t])] for t in topics})
    for t in topics:
        assert len(runs[0][t]) == len(runs[1][t]) > 20, t
        assert runs[0][t] == runs[1][t], f"{t} differs between the two runs"
