"""msg_adapters.diagnostic_cdr / status_to_cdr: the planner's status as CDR bytes, checked against two
independent serializers (rosbags' bytes, rclpy's deserialization)."""
from __future__ import annotations

import math

import pytest

pytest.importorskip("rclpy")
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.serialization import deserialize_message  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

import msg_adapters as ma  # noqa: E402
from plannetx_ros.core.types import PlanStatus  # noqa: E402
from plannetx_ros.offline.cdr import to_rosbags  # noqa: E402

TS = get_typestore(Stores.ROS2_JAZZY)
DIAG = "diagnostic_msgs/msg/DiagnosticArray"
STATUSES = [
    PlanStatus(planner="mpc", success=True, solver_status="optimal", solve_time_s=0.000512, iterations=7),
    PlanStatus(planner="plannetx", success=False, solver_status="braking", solve_time_s=1e-300,
               fallback_used=True, message="lead prediction stale (0.7 s > 0.5): braking plan — ünïcode"),
]
EXTRAS = [{}, {"event": "plan", "lead_age_s": math.nan, "speed_limit_age_s": math.inf, "plans": 3, "ok": True,
               "last_invalid": "", "abc": "x" * 5}]


@pytest.mark.parametrize("stamp", [0, 1_234_567_890_123, 2 ** 31 * 10 ** 9 - 1])
@pytest.mark.parametrize("status", STATUSES)
@pytest.mark.parametrize("extra", EXTRAS)
def test_status_cdr_is_the_message_status_to_msg_builds(stamp, status, extra):
    raw = ma.status_to_cdr(status, stamp, "backend_x", extra)
    msg = ma.status_to_msg(status, stamp, "backend_x", extra)
    assert raw == bytes(TS.serialize_cdr(to_rosbags(msg, DIAG), DIAG))
    back = deserialize_message(raw, DiagnosticArray)
    assert ma.msg_to_diagnostics(back) == ma.msg_to_diagnostics(msg)
    assert ma.time_to_ns(back.header.stamp) == stamp and back.header.frame_id == ""
    assert back.status[0].hardware_id == "plannetx"


def test_diagnostic_cdr_event_and_bad_input():
    values = {"planner": "mpc", "event": "switch", "switches": 1}
    raw = ma.diagnostic_cdr(ma.PLANNER_STATUS_NAME, 5, 1, "switched planner mpc -> brake", values)
    assert raw == bytes(TS.serialize_cdr(to_rosbags(
        ma.diagnostic_msg(ma.PLANNER_STATUS_NAME, 5, 1, "switched planner mpc -> brake", values), DIAG), DIAG))
    with pytest.raises(ValueError, match="level must be"):
        ma.diagnostic_cdr("x", 0, 7, "", {})
    with pytest.raises(ValueError, match="stamp"):
        ma.diagnostic_cdr("x", -1, 0, "", {})
