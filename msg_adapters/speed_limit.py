"""``std_msgs/Float64MultiArray`` <-> ``SpeedLimit``: data ``[v_max_1, v_max_2, s_change]``.

v in m/s, s_change in m along the lane (``+inf`` = no change ahead). The layout has one dimension
of size 3 whose label names the entries.
"""
from __future__ import annotations

import math
from typing import Any

from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout

from plannetx_ros.core.types import SpeedLimit

SPEED_LIMIT_LABEL = "v_max_1,v_max_2,s_change"


def speed_limit_to_msg(limit: Any) -> Float64MultiArray:
    """``SpeedLimit`` (or a 3-tuple) -> Float64MultiArray."""
    lim = SpeedLimit.coerce(limit)
    layout = MultiArrayLayout(dim=[MultiArrayDimension(label=SPEED_LIMIT_LABEL, size=3, stride=3)], data_offset=0)
    return Float64MultiArray(layout=layout, data=[lim.v_max_1, lim.v_max_2, lim.s_change])


def msg_to_speed_limit(msg: Any) -> SpeedLimit:
    """Float64MultiArray -> ``SpeedLimit``; ValueError for a wrong length, NaN, v <= 0 or a bad layout."""
    try:
        data = [float(v) for v in msg.data]
        offset = int(msg.layout.data_offset)
    except (AttributeError, TypeError, ValueError):
        raise ValueError(f"speed_limit: not a std_msgs/Float64MultiArray ({type(msg).__name__})") from None
    if offset != 0:
        raise ValueError(f"speed_limit: layout.data_offset must be 0, got {offset}")
    if len(data) != 3:
        raise ValueError(f"speed_limit: expected 3 values [v_max_1, v_max_2, s_change], got {len(data)}")
    if any(math.isnan(v) for v in data):
        raise ValueError("speed_limit: contains NaN")
    return SpeedLimit(*data)
