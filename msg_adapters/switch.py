"""The planner switch protocol over ROS parameters: a machine-readable code in front of the reason.

A rejected ``set_parameters`` request carries only a string reason (``SetParametersResult.reason``).
The planner node writes it as ``"[<code>] <text>"``; clients decide with :func:`should_retry`, never
by matching the text:

- ``building``: the backend is being built in the background; retry the same request shortly;
- ``rejected``: the value is invalid (unknown backend, a build that failed, a bad parameter value);
  retrying does not help.
"""
from __future__ import annotations

import re
from typing import Optional

BUILDING = "building"
REJECTED = "rejected"
REASON_CODES: tuple[str, ...] = (BUILDING, REJECTED)

_CODE = re.compile(r"^\[([a-z_]+)\] ")


def switch_reason(code: str, text: str) -> str:
    """The reason string ``"[code] text"``; ValueError for a code not in :data:`REASON_CODES`."""
    if code not in REASON_CODES:
        raise ValueError(f"switch reason code must be one of {', '.join(REASON_CODES)}, got {code!r}")
    return f"[{code}] {text}"


def reason_code(reason: str) -> Optional[str]:
    """The code of a reason written by :func:`switch_reason`, or None for any other string."""
    m = _CODE.match(reason or "")
    return m.group(1) if m and m.group(1) in REASON_CODES else None


def should_retry(successful: bool, reason: str) -> bool:
    """True if a rejected request should be sent again (the backend is still being built)."""
    return not successful and reason_code(reason) == BUILDING
