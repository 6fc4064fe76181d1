"""Time conversions: integer nanoseconds <-> ``builtin_interfaces`` Time/Duration, ``rosgraph_msgs/Clock``."""
from __future__ import annotations

import math
from typing import Any

from builtin_interfaces.msg import Duration, Time
from rosgraph_msgs.msg import Clock

_NS = 1_000_000_000
_MAX_SEC = 2 ** 31 - 1


def ns_to_time(ns: int) -> Time:
    """Non-negative integer nanoseconds -> ``builtin_interfaces/Time``."""
    ns = int(ns)
    if ns < 0 or ns // _NS > _MAX_SEC:
        raise ValueError(f"stamp: {ns} ns is outside [0, 2^31 s)")
    return Time(sec=ns // _NS, nanosec=ns % _NS)


def time_to_ns(t: Any) -> int:
    """``builtin_interfaces/Time`` (or anything with ``sec``/``nanosec``) -> integer nanoseconds."""
    try:
        sec, nsec = int(t.sec), int(t.nanosec)
    except (AttributeError, TypeError, ValueError):
        raise ValueError(f"stamp: not a builtin_interfaces/Time ({t!r})") from None
    if sec < 0 or not 0 <= nsec < _NS:
        raise ValueError(f"stamp: invalid time sec={sec} nanosec={nsec}")
    return sec * _NS + nsec


def s_to_duration(seconds: float) -> Duration:
    """Seconds (finite, >= 0) -> ``builtin_interfaces/Duration`` rounded to the nanosecond."""
    if not math.isfinite(seconds) or seconds < 0:
        raise ValueError(f"time_from_start: {seconds} s must be finite and >= 0")
    ns = int(round(seconds * _NS))
    return Duration(sec=ns // _NS, nanosec=ns % _NS)


def duration_to_s(d: Any) -> float:
    """``builtin_interfaces/Duration`` -> seconds (float)."""
    try:
        sec, nsec = int(d.sec), int(d.nanosec)
    except (AttributeError, TypeError, ValueError):
        raise ValueError(f"time_from_start: not a builtin_interfaces/Duration ({d!r})") from None
    if not 0 <= nsec < _NS:
        raise ValueError(f"time_from_start: invalid nanosec {nsec}")
    return sec + nsec * 1e-9


def clock_msg(ns: int) -> Clock:
    """Simulated time in ns -> ``rosgraph_msgs/Clock``."""
    return Clock(clock=ns_to_time(ns))


def clock_to_ns(msg: Any) -> int:
    """``rosgraph_msgs/Clock`` -> ns."""
    return time_to_ns(msg.clock)
