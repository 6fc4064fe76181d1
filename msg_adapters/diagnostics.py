"""``diagnostic_msgs/DiagnosticArray`` for planner, player and logger status.

One ``DiagnosticStatus`` per array; its ``values`` are ``KeyValue`` pairs (strings). The planner's
keys: planner, backend, success, solver_status, solve_time_s, iterations, fallback_used, message,
objective, max_slack, lead_input, lead_age_s, speed_limit_input, speed_limit_age_s, invalid_inputs,
last_invalid, plans, switches, last_switch, event (see README "Integrator's guide").
"""
from __future__ import annotations

import math
import struct
from typing import Any, Mapping, Optional, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from std_msgs.msg import Header

from plannetx_ros.core.types import PlanStatus

from .stamps import ns_to_time, time_to_ns
from .topics import LOGGER_STATUS_NAME, PLANNER_STATUS_NAME, PLAYER_STATUS_NAME  # noqa: F401  (re-exported)

OK, WARN, ERROR = 0, 1, 2
_CDR_LE = b"\x00\x01\x00\x00"
_U32, _STAMP = struct.Struct("<I"), struct.Struct("<iI")
_PAD = (b"", b"\x00", b"\x00\x00", b"\x00\x00\x00")


def _fmt(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else str(value)
    return str(value)


def diagnostic_msg(name: str, stamp_ns: int, level: int, message: str, values: Mapping[str, Any],
                   hardware_id: str = "plannetx") -> DiagnosticArray:
    """A DiagnosticArray with one status ``name`` at ``stamp_ns``; values are formatted as strings."""
    if level not in (OK, WARN, ERROR, 3):
        raise ValueError(f"level must be 0 (OK), 1 (WARN), 2 (ERROR) or 3 (STALE), got {level}")
    st = DiagnosticStatus(level=bytes([level]), name=name, message=str(message), hardware_id=hardware_id,
                          values=[KeyValue(key=str(k), value=_fmt(v)) for k, v in values.items()])
    return DiagnosticArray(header=Header(stamp=ns_to_time(stamp_ns)), status=[st])


def _cdr_strings(parts: list[bytes], size: int, texts: Sequence[str]) -> int:
    """Append CDR strings (4-byte aligned uint32 length with the NUL, bytes, NUL) to ``parts``; ``size`` is
    the bytes so far after the 4-byte encapsulation header (alignment counts from there). Returns the new size."""
    for text in texts:
        raw = text.encode()
        pad = -size % 4
        parts.append(_PAD[pad] + _U32.pack(len(raw) + 1) + raw + b"\x00")
        size += pad + 5 + len(raw)
    return size


def diagnostic_cdr(name: str, stamp_ns: int, level: int, message: str, values: Mapping[str, Any],
                   hardware_id: str = "plannetx") -> bytes:
    """The serialized (CDR, little endian) ``diagnostic_msg(name, stamp_ns, level, message, values,
    hardware_id)``, for ``Publisher.publish``: the same bytes as rosbags' serializer and the same
    message after rclpy's deserialization (tested), without building ~25 ``KeyValue`` objects and
    rclpy's Python-to-C conversion of them on every publish (the planner's per-plan status)."""
    if level not in (OK, WARN, ERROR, 3):
        raise ValueError(f"level must be 0 (OK), 1 (WARN), 2 (ERROR) or 3 (STALE), got {level}")
    stamp = ns_to_time(stamp_ns)
    # stamp (8), empty frame_id (4 + 1), pad (3), one DiagnosticStatus (4), level (1)
    parts = [_CDR_LE, _STAMP.pack(stamp.sec, stamp.nanosec), b"\x01\x00\x00\x00\x00\x00\x00\x00",
             b"\x01\x00\x00\x00", bytes([level])]
    size = _cdr_strings(parts, 21, (str(name), str(message), str(hardware_id)))
    pad = -size % 4
    parts.append(_PAD[pad] + _U32.pack(len(values)))
    size += pad + 4
    texts: list[str] = []
    for k, v in values.items():
        texts.append(str(k))
        texts.append(_fmt(v))
    _cdr_strings(parts, size, texts)
    return b"".join(parts)


def _planner_status(status: PlanStatus, backend: str,
                    extra: Optional[Mapping[str, Any]]) -> tuple[int, str, dict[str, Any]]:
    """(level, message, values) of the planner's status for one plan."""
    values: dict[str, Any] = {
        "planner": status.planner, "backend": backend, "success": bool(status.success),
        "solver_status": status.solver_status, "solve_time_s": float(status.solve_time_s),
        "iterations": int(status.iterations), "fallback_used": bool(status.fallback_used),
        "message": status.message, "objective": float(status.objective), "max_slack": float(status.max_slack),
    }
    values.update(extra or {})
    level = OK if status.success and not status.fallback_used else WARN
    if status.fallback_used:
        level = ERROR
    return level, status.message or status.solver_status, values


def status_to_msg(status: PlanStatus, stamp_ns: int, backend: str,
                  extra: Optional[Mapping[str, Any]] = None) -> DiagnosticArray:
    """The planner's status for one plan (stamp = the ego_state stamp it answers)."""
    return diagnostic_msg(PLANNER_STATUS_NAME, stamp_ns, *_planner_status(status, backend, extra))


def status_to_cdr(status: PlanStatus, stamp_ns: int, backend: str, extra: Optional[Mapping[str, Any]] = None) -> bytes:
    """``status_to_msg`` serialized (see :func:`diagnostic_cdr`)."""
    return diagnostic_cdr(PLANNER_STATUS_NAME, stamp_ns, *_planner_status(status, backend, extra))


def msg_to_diagnostics(msg: Any) -> list[tuple[str, int, str, dict[str, str]]]:
    """DiagnosticArray -> [(name, level, message, {key: value})] (works on rclpy and rosbags messages)."""
    try:
        out = []
        for st in msg.status:
            level = st.level
            level = level[0] if isinstance(level, (bytes, bytearray)) else int(level)
            out.append((str(st.name), int(level), str(st.message), {str(kv.key): str(kv.value) for kv in st.values}))
        return out
    except (AttributeError, TypeError, IndexError):
        raise ValueError(f"status: not a diagnostic_msgs/DiagnosticArray ({type(msg).__name__})") from None


def msg_to_status(msg: Any, name: str = PLANNER_STATUS_NAME) -> tuple[dict[str, str], int]:
    """The ``name`` status of a DiagnosticArray as ({key: value}, header stamp ns); ValueError if absent."""
    for st_name, level, message, values in msg_to_diagnostics(msg):
        if st_name == name:
            values = dict(values)
            values.setdefault("level", str(level))
            values.setdefault("status_message", message)
            return values, time_to_ns(msg.header.stamp)
    raise ValueError(f"status: no DiagnosticStatus named {name!r}")


LOGGER_COUNT_PREFIX = "count:"           # mcap_logger/status: "count:<topic>" = messages recorded on <topic>
LOGGER_CONNECTED_KEY = "connected_topics"  # ... comma-separated topics with a matched publisher


def msg_to_logger_status(msg: Any) -> tuple[dict[str, int], set[str], dict[str, str]]:
    """An ``mcap_logger/status`` message -> (messages recorded per topic, topics with a matched
    publisher, every value). ValueError/KeyError as :func:`msg_to_status`."""
    values, _ = msg_to_status(msg, LOGGER_STATUS_NAME)
    n = len(LOGGER_COUNT_PREFIX)
    counts = {k[n:]: int(v) for k, v in values.items() if k.startswith(LOGGER_COUNT_PREFIX)}
    connected = {t for t in values.get(LOGGER_CONNECTED_KEY, "").split(",") if t}
    return counts, connected, values
