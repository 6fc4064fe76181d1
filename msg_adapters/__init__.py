"""Pure conversions between ``plannetx_ros.core.types`` and ROS 2 messages (DESIGN.md section 4).

Nothing here creates a node. ``*_to_msg`` functions build rclpy message objects; ``msg_to_*``
functions read any object with the ROS field names (rclpy messages, or the messages that
``rosbags`` deserializes from a bag) and raise ``ValueError`` naming the problem for invalid input.
"""
from .cdr import LeadCdrDecoder, PlanCdrBuffer
from .diagnostics import (
                         LOGGER_CONNECTED_KEY,
                         LOGGER_COUNT_PREFIX,
                         LOGGER_STATUS_NAME,
                         PLANNER_STATUS_NAME,
                         PLAYER_STATUS_NAME,
                         diagnostic_cdr,
                         diagnostic_msg,
                         msg_to_diagnostics,
                         msg_to_logger_status,
                         msg_to_status,
                         status_to_cdr,
                         status_to_msg,
)
from .speed_limit import SPEED_LIMIT_LABEL, msg_to_speed_limit, speed_limit_to_msg
from .stamps import clock_msg, clock_to_ns, duration_to_s, ns_to_time, s_to_duration, time_to_ns
from .trajectory import (
                         DEFAULT_FRAME,
                         JOINT,
                         SNAP_JOINT,
                         lead_to_msg,
                         msg_stamp_ns,
                         msg_to_controls,
                         msg_to_lead,
                         msg_to_plan_states,
                         msg_to_state,
                         plan_to_msgs,
                         state_to_msg,
)

__all__ = [
    "ns_to_time", "time_to_ns", "duration_to_s", "s_to_duration", "clock_msg", "clock_to_ns",
    "JOINT", "SNAP_JOINT", "DEFAULT_FRAME", "state_to_msg", "msg_to_state", "lead_to_msg", "msg_to_lead",
    "plan_to_msgs", "msg_to_plan_states", "msg_to_controls", "msg_stamp_ns", "PlanCdrBuffer", "LeadCdrDecoder",
    "SPEED_LIMIT_LABEL", "speed_limit_to_msg", "msg_to_speed_limit",
    "PLANNER_STATUS_NAME", "PLAYER_STATUS_NAME", "LOGGER_STATUS_NAME", "status_to_msg", "msg_to_status",
    "LOGGER_COUNT_PREFIX", "LOGGER_CONNECTED_KEY", "msg_to_logger_status",
    "diagnostic_msg", "diagnostic_cdr", "status_to_cdr", "msg_to_diagnostics",
]
