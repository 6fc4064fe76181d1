"""The topic contract (msg_adapters.topics) and the switch protocol (msg_adapters.switch)."""
from __future__ import annotations

import subprocess
import sys
import time
from types import SimpleNamespace

import pytest

from msg_adapters import switch, topics


def test_topic_contract_is_the_design():
    assert topics.NAMESPACE == "/plannetx"
    assert topics.NODES == ("scenario_player", "planner", "mcap_logger")
    assert topics.PLANNER_NODE_FQN == "/plannetx/planner"
    assert topics.TOPIC_TYPES == {
        "/plannetx/scenario/ego_state": "trajectory_msgs/msg/JointTrajectory",
        "/plannetx/scenario/lead_prediction": "trajectory_msgs/msg/JointTrajectory",
        "/plannetx/scenario/speed_limit": "std_msgs/msg/Float64MultiArray",
        "/plannetx/planner/plan": "trajectory_msgs/msg/JointTrajectory",
        "/plannetx/planner/controls": "trajectory_msgs/msg/JointTrajectory",
        "/plannetx/planner/status": "diagnostic_msgs/msg/DiagnosticArray",
        "/plannetx/scenario/status": "diagnostic_msgs/msg/DiagnosticArray",
        "/plannetx/mcap_logger/status": "diagnostic_msgs/msg/DiagnosticArray",
        "/clock": "rosgraph_msgs/msg/Clock",
    }
    assert {topics.fq(t) for t in topics.DEFAULT_LOG_TOPICS} <= set(topics.TOPIC_TYPES)
    for type_name in set(topics.TOPIC_TYPES.values()):
        cls = topics.message_class(type_name)
        assert cls.__name__ == type_name.rsplit("/", 1)[1]
    with pytest.raises(ValueError, match="pkg/msg/Type"):
        topics.message_class("std_srvs/srv/Trigger")


def test_topic_contract_imports_no_ros_until_asked():
    code = ("import sys, msg_adapters.topics; bad = [m for m in sys.modules if m.split('.')[0] == 'rclpy']; "
            "print(bad); sys.exit(1 if bad else 0)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stdout + r.stderr
    q = topics.interface_qos(7)
    assert q.depth == 7 and q.reliability.name == "RELIABLE" and q.durability.name == "VOLATILE"
    assert topics.logger_status_qos().durability.name == "TRANSIENT_LOCAL"


def test_switch_reason_codes_drive_the_retry():
    building = switch.switch_reason(switch.BUILDING, "planner 'plannetx' is being built; retry in a moment")
    assert switch.reason_code(building) == "building" and switch.should_retry(False, building)
    rejected = switch.switch_reason(switch.REJECTED, "unknown planner 'x'; retry in a moment")
    assert switch.reason_code(rejected) == "rejected" and not switch.should_retry(False, rejected)
    assert not switch.should_retry(True, building)
    assert switch.reason_code("retry in a moment") is None and not switch.should_retry(False, "retry in a moment")
    with pytest.raises(ValueError, match="building, rejected"):
        switch.switch_reason("later", "x")


class _Answer:
    """A set_parameters future: answered (with a SetParametersResult-like result) or never."""

    def __init__(self, successful=None, reason=""):
        self.answered = successful is not None
        self._result = SimpleNamespace(results=[SimpleNamespace(successful=successful, reason=reason)])

    def done(self):
        return self.answered

    def result(self):
        return self._result


def test_request_switch_sends_again_a_request_left_unanswered_and_retries_while_building():
    building = switch.switch_reason(switch.BUILDING, "planner 'plannetx' is being built")
    answers = iter([_Answer(), _Answer(False, building), _Answer(True, "")])   # lost, building, accepted
    sent, waits = [], []

    def send():
        sent.append(next(answers))
        return sent[-1]

    ok, reason = switch.request_switch(send, lambda fut, s: waits.append(s), timeout=5.0, resend_s=0.01)
    assert (ok, reason) == (True, "") and len(sent) == 3
    assert all(0 < s <= 0.01 for s in waits)   # each request is waited for resend_s at most


def test_request_switch_gives_up_at_the_timeout_naming_the_node_and_keeps_a_rejection():
    sent = []
    with pytest.raises(ValueError, match=r"^/plannetx/planner did not answer the parameter request within 0.05 s$"):
        switch.request_switch(lambda: sent.append(_Answer()) or sent[-1], lambda fut, s: time.sleep(s),
                              timeout=0.05, who="/plannetx/planner", resend_s=0.01)
    assert len(sent) >= 2   # sent again before giving up
    rejected = switch.switch_reason(switch.REJECTED, "unknown planner 'x'")
    answer = switch.request_switch(lambda: _Answer(False, rejected), lambda fut, s: None, timeout=5.0)
    assert answer == (False, rejected)   # a rejection is the answer, not retried


def test_launch_file_and_installed_params_follow_the_contract():
    import ast
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    src = (root / "launch" / "plannetx.launch.py").read_text(encoding="utf-8")
    tree = ast.parse(src)
    assert any(isinstance(n, ast.FunctionDef) and n.name == "generate_launch_description" for n in tree.body)
    assert f'NAMESPACE = "{topics.NAMESPACE}"' in src
    for node in topics.NODES:
        assert f'executable="{node}", name="{node}"' in src and f'params, "{node}.yaml"' in src
    setup = (root / "setup.py").read_text(encoding="utf-8")
    assert 'glob("launch/*.launch.py")' in setup and '"rosbags' in setup
    # params/ holds the nodes' and the OCP's parameters, nothing else (training recipes: configs/train/)
    assert sorted(p.stem for p in (root / "params").glob("*.yaml")) == sorted(["ocp", *topics.NODES])
    trained = {"plannetx", "plannetx_enc", "plannetx_lu", "bc"}   # a recipe per shipped trained model
    assert trained <= {p.stem for p in (root / "configs" / "train").glob("*.yaml")}
