"""The ROS topic contract (DESIGN.md section 4): namespace, node names, topic names, types and QoS.

Every node, command, bag reader and test takes these names from here. Relative names
(``EGO_STATE``) are what a node in :data:`NAMESPACE` passes to ``create_publisher``; the ``*_TOPIC``
constants are the fully qualified names a bag records and a client outside the namespace uses.
The module imports no ROS package at import time (bag readers use it without rclpy); only
:func:`interface_qos` imports ``rclpy.qos``.
"""
from __future__ import annotations

from typing import Any

NAMESPACE = "/plannetx"

# Node names (the console scripts ``ros2 run plannetx_ros <name>`` carry the same names).
PLAYER_NODE = "scenario_player"
PLANNER_NODE = "planner"
LOGGER_NODE = "mcap_logger"
NODES: tuple[str, ...] = (PLAYER_NODE, PLANNER_NODE, LOGGER_NODE)

# Topic names relative to NAMESPACE (CLOCK is absolute).
EGO_STATE = "scenario/ego_state"
LEAD_PREDICTION = "scenario/lead_prediction"
SPEED_LIMIT = "scenario/speed_limit"
SCENARIO_STATUS = "scenario/status"
PLAN = "planner/plan"
CONTROLS = "planner/controls"
PLANNER_STATUS = "planner/status"
LOGGER_STATUS = "mcap_logger/status"
CLOCK = "/clock"

# ROS message types, "pkg/msg/Type".
JOINT_TRAJECTORY = "trajectory_msgs/msg/JointTrajectory"
FLOAT64_MULTI_ARRAY = "std_msgs/msg/Float64MultiArray"
DIAGNOSTIC_ARRAY = "diagnostic_msgs/msg/DiagnosticArray"
CLOCK_TYPE = "rosgraph_msgs/msg/Clock"


def fq(name: str) -> str:
    """The fully qualified topic (or node) name: ``name`` if absolute, else ``NAMESPACE/name``."""
    return name if name.startswith("/") else f"{NAMESPACE}/{name}"


EGO_STATE_TOPIC = fq(EGO_STATE)
LEAD_PREDICTION_TOPIC = fq(LEAD_PREDICTION)
SPEED_LIMIT_TOPIC = fq(SPEED_LIMIT)
SCENARIO_STATUS_TOPIC = fq(SCENARIO_STATUS)
PLAN_TOPIC = fq(PLAN)
CONTROLS_TOPIC = fq(CONTROLS)
PLANNER_STATUS_TOPIC = fq(PLANNER_STATUS)
LOGGER_STATUS_TOPIC = fq(LOGGER_STATUS)

# Fully qualified node names (the targets of parameter services, e.g. ``/plannetx/planner``).
PLAYER_NODE_FQN = fq(PLAYER_NODE)
PLANNER_NODE_FQN = fq(PLANNER_NODE)
LOGGER_NODE_FQN = fq(LOGGER_NODE)

# Interface topics (fully qualified) and their types.
TOPIC_TYPES: dict[str, str] = {
    EGO_STATE_TOPIC: JOINT_TRAJECTORY,
    LEAD_PREDICTION_TOPIC: JOINT_TRAJECTORY,
    SPEED_LIMIT_TOPIC: FLOAT64_MULTI_ARRAY,
    PLAN_TOPIC: JOINT_TRAJECTORY,
    CONTROLS_TOPIC: JOINT_TRAJECTORY,
    PLANNER_STATUS_TOPIC: DIAGNOSTIC_ARRAY,
    SCENARIO_STATUS_TOPIC: DIAGNOSTIC_ARRAY,
    LOGGER_STATUS_TOPIC: DIAGNOSTIC_ARRAY,
    CLOCK: CLOCK_TYPE,
}

# The scenario inputs the player publishes (a subscriber to all three counts as a planner for
# the player's ``wait_for_subscribers``).
SCENARIO_INPUTS: tuple[str, ...] = (EGO_STATE, LEAD_PREDICTION, SPEED_LIMIT)

# What the logger records by default (relative names, CLOCK absolute).
DEFAULT_LOG_TOPICS: tuple[str, ...] = (EGO_STATE, LEAD_PREDICTION, SPEED_LIMIT, SCENARIO_STATUS,
                                       PLAN, CONTROLS, PLANNER_STATUS, CLOCK)

# DiagnosticStatus.name of each node's status.
PLANNER_STATUS_NAME = f"{NAMESPACE.lstrip('/')}/{PLANNER_NODE}"
PLAYER_STATUS_NAME = f"{NAMESPACE.lstrip('/')}/{PLAYER_NODE}"
LOGGER_STATUS_NAME = f"{NAMESPACE.lstrip('/')}/{LOGGER_NODE}"

DEFAULT_QOS_DEPTH = 10


def message_class(type_name: str) -> Any:
    """The rclpy message class of ``"pkg/msg/Type"`` (imports the ROS message package)."""
    import importlib

    pkg, kind, name = type_name.split("/")
    if kind != "msg":
        raise ValueError(f"expected a 'pkg/msg/Type' message type, got {type_name!r}")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def interface_qos(depth: int = DEFAULT_QOS_DEPTH) -> Any:
    """The QoS of every interface topic: reliable, volatile, keep-last(``depth``) (an rclpy QoSProfile)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=int(depth), reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def logger_status_qos() -> Any:
    """The QoS of ``mcap_logger/status``: reliable, transient local, keep-last(1), so a late subscriber
    (the player waiting for the recording to start) still gets the latest status."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
