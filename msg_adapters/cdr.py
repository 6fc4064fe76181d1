"""Plan and controls as ready-to-publish CDR bytes (the planner's hot path, DESIGN.md section 4).

rclpy converts a 31-point ``JointTrajectory`` from Python to C on every ``publish``: measured
~175 us for the plan and ~160 us for the controls here, while publishing the same message as
serialized bytes costs ~6 us. Only numbers change from one plan to the next (same joint, frame,
point count and ``time_from_start`` grid), so the exact CDR of each message is built once (with
rosbags' serializer: rclpy's ``serialize_message`` pads the buffer, see ROS2_ON_PYPI.md section 6)
and each plan overwrites the stamp and the doubles in place. Subscribers and bags see exactly the
message :class:`PlanMessageBuffer` would publish (tested byte for byte and after deserialization).
"""
from __future__ import annotations

from typing import Any

import numpy as np

from plannetx_ros.core.types import Plan

from .trajectory import DEFAULT_FRAME, JOINT, SNAP_JOINT, check_plan_shape

_NS = 1_000_000_000
_SEC, _NSEC = 0x12345678, 0x0ABCDEF1  # stamp sentinels of the template (unique 4-byte patterns)


def _cdr_template(ts: Any, joint: str, frame_id: str, n_points: int, t_d: float, fields: int) -> tuple:
    """(bytes, offsets (n_points, fields), stamp offset): the CDR of a trajectory whose doubles are
    unique sentinels, so that each value's byte offset can be found by search."""
    T = ts.types
    sentinels = 1.0e9 + np.arange(n_points * fields, dtype=np.float64).reshape(n_points, fields) * 0.5
    points = []
    for k in range(n_points):
        ns = int(round(k * t_d * _NS))
        vals = [np.array([sentinels[k, f]]) for f in range(fields)]
        empty = np.zeros(0, dtype=np.float64)
        points.append(T["trajectory_msgs/msg/JointTrajectoryPoint"](
            positions=vals[0], velocities=vals[1] if fields > 1 else empty,
            accelerations=vals[2] if fields > 2 else empty, effort=vals[3] if fields > 3 else empty,
            time_from_start=T["builtin_interfaces/msg/Duration"](sec=ns // _NS, nanosec=ns % _NS)))
    header = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=_SEC, nanosec=_NSEC),
                                      frame_id=frame_id)
    msg = T["trajectory_msgs/msg/JointTrajectory"](header=header, joint_names=[joint], points=points)
    raw = bytes(ts.serialize_cdr(msg, "trajectory_msgs/msg/JointTrajectory"))
    offsets = np.empty((n_points, fields), dtype=np.int64)
    for k in range(n_points):
        for f in range(fields):
            pat = np.float64(sentinels[k, f]).tobytes()
            pos = raw.find(pat)
            if pos < 0 or raw.find(pat, pos + 1) >= 0 or (pos - 4) % 8:
                raise RuntimeError(f"CDR template: value {k},{f} not found once at an aligned offset")
            offsets[k, f] = pos
    stamp = raw.find(np.uint32(_SEC).tobytes() + np.uint32(_NSEC).tobytes())
    if stamp < 0:
        raise RuntimeError("CDR template: stamp not found")
    return raw, offsets, stamp


class _CdrTrajectory:
    def __init__(self, ts: Any, joint: str, frame_id: str, n_points: int, t_d: float, fields: int) -> None:
        raw, offsets, stamp = _cdr_template(ts, joint, frame_id, n_points, t_d, fields)
        self.size = len(raw)
        padded = 4 + -(-(len(raw) - 4) // 8) * 8
        self._buf = np.zeros(padded, dtype=np.uint8)
        self._buf[:len(raw)] = np.frombuffer(raw, dtype=np.uint8)
        self._f64 = self._buf[4:].view("<f8")          # CDR aligns doubles to 8 bytes after the 4-byte header
        self._idx = ((offsets - 4) // 8).reshape(-1)
        self._stamp = self._buf[stamp:stamp + 8].view("<u4")

    def fill(self, values: np.ndarray, stamp_ns: int) -> bytes:
        self._f64[self._idx] = values.reshape(-1)
        self._stamp[0], self._stamp[1] = divmod(int(stamp_ns), _NS)
        return self._buf[:self.size].tobytes()


class PlanCdrBuffer:
    """``fill(plan, stamp_ns) -> (plan_bytes, controls_bytes)``: the serialized ``planner/plan`` and
    ``planner/controls`` messages for ``Publisher.publish`` (same content as ``PlanMessageBuffer.fill``)."""

    def __init__(self, horizon: int, t_d: float, frame_id: str = DEFAULT_FRAME) -> None:
        from rosbags.typesys import Stores, get_typestore

        if horizon < 1 or not (np.isfinite(t_d) and t_d > 0):
            raise ValueError(f"PlanCdrBuffer: horizon must be >= 1 and t_d > 0, got {horizon}, {t_d}")
        ts = get_typestore(Stores.ROS2_JAZZY)
        self.horizon = int(horizon)
        self._traj = _CdrTrajectory(ts, JOINT, str(frame_id), horizon + 1, t_d, 4)
        self._ctrl = _CdrTrajectory(ts, SNAP_JOINT, str(frame_id), horizon, t_d, 1)

    def fill(self, plan: Plan, stamp_ns: int) -> tuple[bytes, bytes]:
        X, U = check_plan_shape(plan, self.horizon)
        stamp_ns = int(stamp_ns)
        if stamp_ns < 0 or stamp_ns // _NS >= 2 ** 31:
            raise ValueError(f"stamp: {stamp_ns} ns is outside [0, 2^31 s)")
        return self._traj.fill(X, stamp_ns), self._ctrl.fill(U, stamp_ns)
