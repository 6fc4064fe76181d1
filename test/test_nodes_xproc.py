"""Cross-process: the three console scripts in their own ROS domain; swap from another process; bag read back."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rclpy")
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

import msg_adapters as ma  # noqa: E402
from msg_adapters.topics import interface_qos  # noqa: E402
from plannetx_ros.commands._ros_client import RosClient  # noqa: E402
from plannetx_ros.commands.launch import NodeGroup  # noqa: E402
from plannetx_ros.offline import bag_info, read_messages, run_summary  # noqa: E402

CLI = [str(Path(sys.executable).parent / "plannetx-ros")]
PLAN = "/plannetx/planner/plan"


def _wait_exit(proc, timeout):
    try:
        return proc.wait(timeout)
    except subprocess.TimeoutExpired:
        pytest.fail(f"process {proc.args[0]} did not exit within {timeout} s")


def test_three_processes_lockstep_swap_from_another_process_and_bag(domain_id, ros_env, tmp_path, monkeypatch):
    for k, v in ros_env.items():
        monkeypatch.setenv(k, v)
    bag = tmp_path / "run"
    group = NodeGroup(domain_id, log_dir=tmp_path / "logs")
    client = RosClient(domain_id, "tester")
    plans, status = [], []
    client.node.create_subscription(JointTrajectory, PLAN, plans.append, interface_qos(100))
    client.node.create_subscription(DiagnosticArray, "/plannetx/planner/status",
                                    lambda m: status.append(ma.msg_to_status(m)[0]), interface_qos(100))
    try:
        group.start("mcap_logger", {"output": str(bag)})
        group.start("planner", {"planner": "mpc", "preload_planners": ["mpc", "brake"]})
        bad = subprocess.run(CLI + ["swap", "bogus", "--domain-id", str(domain_id)], env=ros_env,
                             capture_output=True, text=True, timeout=60)
        assert bad.returncode == 1 and "unknown planner 'bogus'" in bad.stdout and "valid planners" in bad.stdout
        # the tester must have discovered the planner's writers before the first plan, or (volatile
        # QoS) that plan never reaches it (one CI run on 2026-12-15 saw the tester get fewer than 36)
        assert client.spin_until(lambda: client.node.count_publishers(PLAN) >= 1 and client.node.count_publishers(
            "/plannetx/planner/status") >= 1, timeout=60.0), "tester did not discover the planner"
        player = group.start("scenario_player", {"scenario": "speed_limit_down_0", "exit_on_done": True,
                                                 "wait_for_subscribers": 2, "wait_for_logger": True,
                                                 # room for the swap process to start, even on a loaded machine
                                                 "min_step_period_s": 0.25})
        assert client.spin_until(lambda: len(plans) >= 5, timeout=60.0), "no plans arrived"
        n_before = len([s for s in status if s.get("event") == "plan"])
        swap = subprocess.Popen(CLI + ["swap", "brake", "--domain-id", str(domain_id)], env=ros_env,
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        assert client.spin_until(lambda: swap.poll() is not None, timeout=60.0)  # keep receiving meanwhile
        out = swap.stdout.read()
        assert swap.returncode == 0 and "planner set to brake" in out, out
        n_seen = len([s for s in status if s.get("event") == "plan"])
        assert _wait_exit(player, 90) == 0
        assert client.spin_until(lambda: len(plans) >= 36, timeout=10.0), f"tester received {len(plans)} of 36 plans"
    finally:
        rcs = group.stop()
        client.close()
    assert rcs["planner"] == 0 and rcs["mcap_logger"] == 0, rcs

    info = bag_info(bag)
    assert info.topics[PLAN][1] == 36 == info.topics["/plannetx/scenario/ego_state"][1]
    assert len(info.switches) == 1 and info.switches[0][1] == "mpc->brake"
    backends = info.backends
    k = backends.index("brake")
    assert backends == ["mpc"] * k + ["brake"] * (36 - k)  # one clean switch, never interleaved
    assert n_before <= k <= n_seen + 2  # the swap took effect on the next plan after the request returned
    # every plan the tester received is in the bag, with its stamp and content
    bag_plans = {ma.msg_stamp_ns(m): ma.msg_to_plan_states(m)[0] for _, _, m in read_messages(bag, [PLAN])}
    for msg in plans:
        X, stamp = ma.msg_to_plan_states(msg)
        assert np.array_equal(bag_plans[stamp], X)
    summary = run_summary(bag)
    assert summary.done and not summary.collision and summary.scenario == "speed_limit_down_0"
    out = subprocess.run(CLI + ["bag-info", str(bag)], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and "mpc->brake" in out.stdout and "/plannetx/planner/plan" in out.stdout


def test_latency_floor_relay_answers_each_ego_state_with_its_stamp(domain_id, ros_env):
    """The transport-floor relay of `bench-ros latency --floor` answers like the planner (same stamp, 31 points)."""
    relay = subprocess.Popen([sys.executable, "-m", "plannetx_ros.commands._relay"], env=ros_env,
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    client = RosClient(domain_id, "floor_tester")
    plans, status = {}, {}
    client.node.create_subscription(JointTrajectory, PLAN, lambda m: plans.setdefault(ma.msg_stamp_ns(m), m),
                                    interface_qos(10))
    client.node.create_subscription(DiagnosticArray, "/plannetx/planner/status",
                                    lambda m: status.setdefault(ma.msg_to_status(m)[1], ma.msg_to_status(m)[0]),
                                    interface_qos(10))
    pub = client.node.create_publisher(JointTrajectory, "/plannetx/scenario/ego_state", interface_qos(10))
    try:
        assert client.spin_until(lambda: pub.get_subscription_count() > 0, timeout=60.0), "relay did not subscribe"
        stamps = [1_000_000_000 + 20_000_000 * i for i in range(5)]
        for st in stamps:
            # resent until answered: the relay may subscribe before its publishers have matched the
            # tester's subscriptions (discovery runs both ways; seen under load), and a reply then is lost
            for _attempt in range(20):
                pub.publish(ma.state_to_msg(np.array([0.0, 10.0, 0.0, 0.0]), st))
                if client.spin_until(lambda st=st: st in plans and st in status, timeout=1.0):
                    break
            assert st in plans and st in status, f"no answer to stamp {st}"
        assert all(len(plans[st].points) == 31 for st in stamps)
        assert all(status[st]["event"] == "plan" and float(status[st]["solve_time_s"]) == 0.0 for st in stamps)
    finally:
        client.close()
        relay.terminate()
        _wait_exit(relay, 20)
