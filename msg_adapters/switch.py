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
import time
from typing import Any, Callable, Optional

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


# A DDS service may drop a response: the server can answer before its reply writer has matched the
# client's reply reader (the discovery race of ROS 2 services, ros2/rmw_fastrtps#390,
# ros2/rmw_connextdds#132); the request is then never answered. Setting the same parameter value
# again is harmless, so an unanswered request is sent again after this many seconds.
RESEND_S = 3.0


def request_switch(send: Callable[[], Any], wait: Callable[[Any, float], None], timeout: float,
                   who: str = "the planner node", resend_s: float = RESEND_S) -> tuple[bool, str]:
    """Send a planner-switch ``set_parameters`` request until it is answered; returns (accepted, reason).

    ``send()`` sends the request and returns its future (``AsyncParameterClient.set_parameters``);
    ``wait(future, seconds)`` spins until the future is done or the seconds have passed. A request left
    unanswered for ``resend_s`` s is sent again (a lost response, see :data:`RESEND_S`); a ``building``
    answer is retried 0.1 s later (:func:`should_retry`); both until ``timeout`` s have passed. ValueError
    naming ``who`` if no request is answered within ``timeout``."""
    deadline = time.monotonic() + timeout
    while True:
        fut = send()
        wait(fut, max(min(resend_s, deadline - time.monotonic()), 0.0))
        if not fut.done():
            if time.monotonic() >= deadline:
                raise ValueError(f"{who} did not answer the parameter request within {timeout:g} s")
            continue
        result = fut.result().results[0]
        if not should_retry(result.successful, result.reason) or time.monotonic() > deadline:
            return bool(result.successful), str(result.reason)
        time.sleep(0.1)
