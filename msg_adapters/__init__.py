"""Pure conversions between ``plannetx_ros.core.types`` and ROS 2 messages (DESIGN.md section 4).

Nothing here creates a node. ``*_to_msg`` functions build rclpy message objects; ``msg_to_*``
functions read any object with the ROS field names (rclpy messages, or the messages that
``rosbags`` deserializes from a bag) and raise ``ValueError`` naming the problem for invalid input.
"""
from .stamps import ns_to_time, time_to_ns, duration_to_s, s_to_duration, clock_msg, clock_to_ns
from .trajectory import (JOINT, SNAP_JOINT, DEFAULT_FRAME, state_to_msg, msg_to_state, lead_to_msg,
                         msg_to_lead, plan_to_msgs, msg_to_plan_states, msg_to_controls, msg_stamp_ns)
from .cdr import LeadCdrDecoder, PlanCdrBuffer
from .speed_limit import SPEED_LIMIT_LABEL, speed_limit_to_msg, msg_to_speed_limit
from .diagnostics import (PLANNER_STATUS_NAME, PLAYER_STATUS_NAME, LOGGER_STATUS_NAME, status_to_msg,
                          msg_to_status, diagnostic_msg, msg_to_diagnostics)

__all__ = [
    "ns_to_time", "time_to_ns", "duration_to_s", "s_to_duration", "clock_msg", "clock_to_ns",
    "JOINT", "SNAP_JOINT", "DEFAULT_FRAME", "state_to_msg", "msg_to_state", "lead_to_msg", "msg_to_lead",
    "plan_to_msgs", "msg_to_plan_states", "msg_to_controls", "msg_stamp_ns", "PlanCdrBuffer", "LeadCdrDecoder",
    "SPEED_LIMIT_LABEL", "speed_limit_to_msg", "msg_to_speed_limit",
    "PLANNER_STATUS_NAME", "PLAYER_STATUS_NAME", "LOGGER_STATUS_NAME", "status_to_msg", "msg_to_status",
    "diagnostic_msg", "msg_to_diagnostics",
]
