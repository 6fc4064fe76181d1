"""Bags across processes: a SIGKILLed logger's bag recovered by bag-reindex (read back with rosbags and
with mcap validating CRCs), the bag player re-planned by a live planner, launch's exit codes, and a
runtime swap with every backend preloaded (no first-step timeout, lands within a step, counted)."""
from __future__ import annotations

import signal
import subprocess
import sys
from collections import Counter

import numpy as np
import pytest

pytest.importorskip("rclpy")
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rosbags.highlevel import AnyReader  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402
from test_bag_offline import write_closed_loop_bag  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

import msg_adapters as ma  # noqa: E402
from msg_adapters.topics import (  # noqa: E402
    EGO_STATE_TOPIC,
    LEAD_PREDICTION_TOPIC,
    LOGGER_STATUS_TOPIC,
    PLAN_TOPIC,
    PLANNER_STATUS_TOPIC,
    SPEED_LIMIT_TOPIC,
    interface_qos,
    logger_status_qos,
)
from plannetx_ros.commands._ros_client import RosClient  # noqa: E402
from plannetx_ros.commands.launch import STOP_ORDER, NodeGroup, run_loop  # noqa: E402
from plannetx_ros.offline import bag_info, load_run, read_messages  # noqa: E402
from plannetx_ros.offline.bagfile import validate_mcap  # noqa: E402

TS = get_typestore(Stores.ROS2_JAZZY)
CLI = [sys.executable, "-m", "plannetx_ros.cli"]


def _env(monkeypatch, ros_env):
    for k, v in ros_env.items():
        monkeypatch.setenv(k, v)


@pytest.mark.slow
def test_sigkill_mid_run_then_reindex_recovers_everything_flushed(domain_id, ros_env, tmp_path, monkeypatch):
    _env(monkeypatch, ros_env)
    bag = tmp_path / "bag"
    group = NodeGroup(domain_id, log_dir=tmp_path / "logs")
    client = RosClient(domain_id, "pub")
    st: dict = {}
    client.node.create_subscription(DiagnosticArray, LOGGER_STATUS_TOPIC,
                                    lambda m: st.update(ma.msg_to_status(m, ma.LOGGER_STATUS_NAME)[0]),
                                    logger_status_qos())
    pub = client.node.create_publisher(JointTrajectory, EGO_STATE_TOPIC, interface_qos(1000))
    sent = 0
    try:
        proc = group.start("mcap_logger", {"output": str(bag), "topics": ["scenario/ego_state"], "status_period_s": 0.1,
                                           "flush_period_s": 0.2, "chunk_size": 1 << 20})
        assert client.spin_until(lambda: st.get("connected") == "1", timeout=60.0)
        for _ in range(300):
            pub.publish(ma.state_to_msg([float(sent), 10.0, 0.0, 0.0], sent))
            sent += 1
            client.executor.spin_once(timeout_sec=0.001)
        assert client.spin_until(lambda: int(st.get("flushed", 0)) == 300, timeout=60.0), st  # on disk
        for _ in range(50):  # into the open chunk: these may be lost
            pub.publish(ma.state_to_msg([float(sent), 10.0, 0.0, 0.0], sent))
            sent += 1
        proc.send_signal(signal.SIGKILL)
        assert proc.wait(30) == -signal.SIGKILL
    finally:
        group.stop()
        client.close()
    assert not (bag / "metadata.yaml").exists()
    info = subprocess.run(CLI + ["bag-info", str(bag)], capture_output=True, text=True, timeout=120)
    assert info.returncode == 2 and "bag-reindex" in info.stderr and "Traceback" not in info.stderr
    out = subprocess.run(CLI + ["bag-reindex", str(bag)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    files = sorted(bag.glob("*.mcap"))
    n_mcap = sum(validate_mcap(f) for f in files)  # mcap's reader, every CRC checked
    with AnyReader([bag], default_typestore=TS) as r:
        s = [ma.msg_to_state(r.deserialize(raw, c.msgtype))[0][0] for c, _, raw in r.messages()]
    assert 300 <= len(s) == n_mcap <= 350
    assert s == [float(i) for i in range(len(s))]  # in order, no gap


@pytest.mark.slow
def test_bag_player_feeds_a_live_planner_every_recorded_ego_state_gets_its_plan(domain_id, ros_env, tmp_path,
                                                                               monkeypatch):
    # Steps logged 2 ms apart (what a logger that stalled and then took its queue records): played on
    # that schedule they come faster than the planner answers, and its keep-last input queue would
    # drop the oldest; three plays into one planner and one logger, each a fresh player process.
    _env(monkeypatch, ros_env)
    src = write_closed_loop_bag(tmp_path / "src", planner="mpc", steps=27, step_ns=2_000_000)
    out = tmp_path / "answers"
    plays = 3
    group = NodeGroup(domain_id, log_dir=tmp_path / "logs")
    try:
        group.start("mcap_logger", {"output": str(out)})
        group.start("planner", {"planner": "mpc", "preload_planners": ["mpc"]})
        for i in range(plays):
            log = tmp_path / f"player{i}.log"
            with open(log, "w") as fh:
                player = subprocess.Popen(
                    [sys.executable, "-m", "plannetx_ros.nodes.bag_player", "--ros-args", "-p", f"bag:={src}",
                     "-p", "wait_for_subscribers:=2", "-p",
                     f"topics:=['{EGO_STATE_TOPIC}','{LEAD_PREDICTION_TOPIC}','{SPEED_LIMIT_TOPIC}']"],
                    env=group.env, stdout=fh, stderr=subprocess.STDOUT)
                try:
                    assert player.wait(180) == 0, log.read_text()
                finally:
                    if player.poll() is None:
                        player.kill()
                        player.wait()
            text = log.read_text()
            assert "playing 84 messages" in text and "without" not in text and "no plan" not in text, (i, text)
    finally:
        rcs = group.stop(order=STOP_ORDER)
    assert rcs == {"mcap_logger": 0, "planner": 0}, rcs
    rec = load_run(src)
    assert len(rec.ego) == 28
    counts: dict = {EGO_STATE_TOPIC: Counter(), PLAN_TOPIC: Counter()}
    for topic, _, msg in read_messages(out, list(counts)):
        counts[topic][ma.msg_stamp_ns(msg)] += 1
    # every recorded ego state is in the new bag once per play, and so is a plan with its stamp
    assert counts[EGO_STATE_TOPIC] == Counter({s: plays for s in rec.ego})
    assert counts[PLAN_TOPIC] == Counter({s: plays for s in rec.ego})
    ans = load_run(out)
    for s in rec.ego:  # the live mpc planner re-plans what the recorded one planned
        np.testing.assert_allclose(ans.plans[s], rec.plans[s], atol=1e-6)


@pytest.mark.slow
def test_launch_reports_a_dead_node_and_a_cut_off_run(domain_id, ros_env, tmp_path, monkeypatch):
    _env(monkeypatch, ros_env)

    def kill_logger(group):
        group.procs["mcap_logger"].kill()

    res = run_loop(domain_id, "braking", 0, "brake", tmp_path / "b1", preload=["brake"], log_dir=tmp_path / "l1",
                   on_started=kill_logger, timeout=120.0)
    assert not res.ok and any("mcap_logger" in p for p in res.problems), res.problems
    res = run_loop(domain_id, "braking", 0, "brake", tmp_path / "b2", preload=["brake"], log_dir=tmp_path / "l2",
                   extra={"scenario_player": {"min_step_period_s": 2.0}}, timeout=40.0)  # the run needs > 60 s
    assert not res.ok and any("cut off" in p for p in res.problems), res.problems
    assert (tmp_path / "b2" / "metadata.yaml").exists()  # the logger still closed its bag cleanly


@pytest.mark.slow
def test_swap_with_all_backends_preloaded_lands_within_a_step_and_is_counted(domain_id, ros_env, tmp_path,
                                                                            monkeypatch):
    _env(monkeypatch, ros_env)
    bag = tmp_path / "bag"
    group = NodeGroup(domain_id, log_dir=tmp_path / "logs")
    client = RosClient(domain_id, "tester")
    plans: list = []
    client.node.create_subscription(DiagnosticArray, PLANNER_STATUS_TOPIC,
                                    lambda m: plans.append(ma.msg_to_status(m)[0]), interface_qos(100))
    try:
        group.start("mcap_logger", {"output": str(bag)})
        group.start("planner", {"planner": "mpc"})  # preload_planners unset: every registered backend
        assert client.spin_until(lambda: client.node.count_publishers(PLANNER_STATUS_TOPIC) >= 1, timeout=600.0)
        player = group.start("scenario_player", {"scenario": "braking_0", "exit_on_done": True,
                                                 "wait_for_subscribers": 2, "wait_for_logger": True,
                                                 "min_step_period_s": 0.25,  # default plan_timeout_s
                                                 "wait_for_planner_s": 600.0})
        n_plans = lambda: sum(1 for s in plans if s.get("event") == "plan")  # noqa: E731
        assert client.spin_until(lambda: n_plans() >= 5, timeout=240.0), "no plans arrived"
        n_before = n_plans()
        # what `plannetx-ros swap` sends (tested in test_nodes_xproc)
        ok, why = client.set_planner("brake", timeout=60.0)
        n_after = n_plans()
        assert ok, why
        assert client.spin_until(lambda: player.poll() is not None, timeout=120.0)
    finally:
        rcs = group.stop(timeout=120.0, order=STOP_ORDER)  # a planner holding every backend exits slowly
        client.close()
    assert rcs == {"mcap_logger": 0, "planner": 0, "scenario_player": 0}, rcs
    run = load_run(bag)
    backends = run.backends()
    k = backends.index("brake")
    assert backends == ["mpc"] * k + ["brake"] * (len(backends) - k)
    assert n_before <= k <= n_after + 1  # within a step of the request's return
    assert run.scenario["timeouts"] == "0"  # the first step did not wait for a build
    info = bag_info(bag)
    assert [w for _, w in info.switches] == ["mpc->brake"]
    # every ego state is in the bag with its inputs and its plan (the player waited for the logger)
    assert sorted(run.plans) == sorted(run.ego) == sorted(run.lead) == sorted(run.limit)
    log = (tmp_path / "logs" / "planner.log").read_text()
    assert log.count("retry in a moment") <= 1
