"""Plan and controls as ready-to-publish CDR bytes (the planner's hot path, DESIGN.md section 4).

rclpy converts a 31-point ``JointTrajectory`` from Python to C on every ``publish``: measured
~175 us for the plan and ~160 us for the controls here, while publishing the same message as
serialized bytes costs ~6 us. Only numbers change from one plan to the next (same joint, frame,
point count and ``time_from_start`` grid), so the exact CDR of each message is built once (with
rosbags' serializer: rclpy's ``serialize_message`` pads the buffer, see ROS2_ON_PYPI.md section 6)
and each plan overwrites the stamp and the doubles in place. Subscribers and bags see exactly the
message :func:`~msg_adapters.trajectory.plan_to_msgs` builds (tested byte for byte and after deserialization).
"""
from __future__ import annotations

import struct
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
    ``planner/controls`` messages for ``Publisher.publish`` (the content of ``plan_to_msgs``)."""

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


_CDR_LE = b"\x00\x01\x00\x00"
_U32, _U32X2, _U32X3 = struct.Struct("<I"), struct.Struct("<II"), struct.Struct("<III")


def _point_layout(n_points: int, phase: int, fields: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Byte offsets, relative to the first point, of the sequence counts (n, 4), the doubles
    (n, fields) and time_from_start (n, 2) of ``n_points`` JointTrajectoryPoints holding ``fields``
    one-value sequences (positions, velocities, ...) and empty others; ``phase`` = offset of the
    first point modulo 8, counted from the end of the 4-byte encapsulation header (CDR alignment)."""
    counts = np.empty((n_points, 4), dtype=np.int64)
    values = np.empty((n_points, fields), dtype=np.int64)
    times = np.empty((n_points, 2), dtype=np.int64)
    o = 0
    for k in range(n_points):
        for f in range(4):
            o += -(phase + o) % 4
            counts[k, f] = o
            o += 4
            if f < fields:
                o += -(phase + o) % 8
                values[k, f] = o
                o += 8
        o += -(phase + o) % 4
        times[k] = (o, o + 4)
        o += 8
    return counts, values, times


class LeadCdrDecoder:
    """``decode(raw) -> (lead (N+1, 3) or None, stamp_ns)``, or ``None`` when the bytes are not in
    the layout :func:`~msg_adapters.trajectory.lead_to_msg` produces (the caller then deserializes and
    uses ``msg_to_lead``, which also interpolates other time grids and names every error).

    The planner's hot path: rclpy's ``deserialize_message`` of a 31-point lead prediction plus
    ``msg_to_lead`` costs ~0.8 ms per cycle on this machine (this: 0.09 ms; BENCHMARKS.md); it reads
    the numbers straight from the wire CDR of a ``raw=True`` subscription with a few vectorised
    gathers (offsets precomputed for both 8-byte phases of the point block). It accepts a message
    only if it passes the same checks as ``msg_to_lead`` on the stage grid (joint, counts, finite
    values, speed >= 0, stamps), so the result is identical (tested).
    """

    def __init__(self, horizon: int, t_d: float) -> None:
        if horizon < 1 or not (np.isfinite(t_d) and t_d > 0):
            raise ValueError(f"LeadCdrDecoder: horizon must be >= 1 and t_d > 0, got {horizon}, {t_d}")
        from .trajectory import _T_TOL

        self.n_points = int(horizon) + 1
        self._joint = JOINT.encode() + b"\x00"
        grid = np.arange(self.n_points) * float(t_d)
        self._t_lo, self._t_hi = grid - _T_TOL, grid + _T_TOL
        self._want_counts = np.tile(np.array([1, 1, 1, 0], dtype="<u4"), (self.n_points, 1))
        self._layouts = {}
        for phase in (0, 4):
            counts, values, times = _point_layout(self.n_points, phase, 3)
            byte = np.arange(4)
            self._layouts[phase] = ((counts[..., None] + byte).reshape(-1),
                                    (values[..., None] + np.arange(8)).reshape(-1),
                                    (times[..., None] + byte).reshape(-1), int(times[-1, 1] + 4))

    def decode(self, raw: bytes) -> "tuple[np.ndarray | None, int] | None":
        """See the class docstring. Never raises for any input bytes."""
        try:
            return self._decode(bytes(raw))
        except (struct.error, ValueError, IndexError, TypeError):  # truncated or foreign: the full path judges
            return None

    def _decode(self, b: bytes) -> "tuple[np.ndarray | None, int] | None":
        if b[:4] != _CDR_LE:
            return None
        sec, nsec, flen = _U32X3.unpack_from(b, 4)
        if sec >= 2 ** 31 or nsec >= _NS:
            return None
        o = 16 + flen
        o += -(o - 4) % 4
        n_joints, jlen = _U32X2.unpack_from(b, o)
        if n_joints != 1 or b[o + 8:o + 8 + jlen] != self._joint:
            return None
        o += 8 + jlen
        o += -(o - 4) % 4
        n = _U32.unpack_from(b, o)[0]
        o += 4
        stamp = sec * _NS + nsec
        if n == 0:
            return None, stamp
        if n != self.n_points:
            return None
        counts, values, times, end = self._layouts[(o - 4) % 8]
        if len(b) < o + end:
            return None
        a = np.frombuffer(b, dtype=np.uint8, offset=o)
        if not np.array_equal(a[counts].view("<u4").reshape(-1, 4), self._want_counts):
            return None
        tt = a[times].view("<u4").reshape(-1, 2)
        if np.any(tt[:, 0] >= 2 ** 31) or np.any(tt[:, 1] >= _NS):  # negative sec, invalid nanosec
            return None
        t = tt[:, 0] + tt[:, 1] * 1e-9
        if np.any(t < self._t_lo) or np.any(t > self._t_hi):
            return None
        lead = a[values].view("<f8").reshape(-1, 3).astype(np.float64)
        if not np.all(np.isfinite(lead)) or np.any(lead[:, 1] < 0):
            return None
        return lead, stamp
