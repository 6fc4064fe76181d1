"""``trajectory_msgs/JointTrajectory`` <-> ego state, lead prediction, plan and controls (DESIGN.md 4).

One point per stage k, ``time_from_start = k * t_d``; joint ``"longitudinal"`` with
``positions=[s]`` (m), ``velocities=[v]`` (m/s), ``accelerations=[a]`` (m/s^2), ``effort=[j]``
(m/s^3, empty where unknown). Controls use joint ``"snap"`` with ``positions=[u]`` (m/s^4).
``header.stamp`` is the time the trajectory starts; ``header.frame_id`` the road frame.
"""
from __future__ import annotations

import math
from typing import Any, Optional, Sequence

import numpy as np
from std_msgs.msg import Header
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from plannetx_ros.core.types import Plan

from .stamps import duration_to_s, ns_to_time, s_to_duration, time_to_ns

JOINT = "longitudinal"
SNAP_JOINT = "snap"
DEFAULT_FRAME = "road"
_T_TOL = 1e-6  # s: tolerance when checking time_from_start against the stage grid


def _header(stamp_ns: int, frame_id: str) -> Header:
    return Header(stamp=ns_to_time(stamp_ns), frame_id=str(frame_id))


def _traj(joint: str, stamp_ns: int, frame_id: str, points: list) -> JointTrajectory:
    return JointTrajectory(header=_header(stamp_ns, frame_id), joint_names=[joint], points=points)


def _point(k: int, t_d: float, s: float, v: float, a: float, j: Optional[float]) -> JointTrajectoryPoint:
    return JointTrajectoryPoint(positions=[float(s)], velocities=[float(v)], accelerations=[float(a)],
                                effort=[] if j is None else [float(j)], time_from_start=s_to_duration(k * t_d))


def _check_finite(what: str, arr: np.ndarray) -> np.ndarray:
    arr = np.asarray(arr, dtype=np.float64)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{what}: contains NaN or Inf")
    return arr


def msg_stamp_ns(msg: Any) -> int:
    """``header.stamp`` of any stamped message, in ns (ValueError if missing/invalid)."""
    try:
        stamp = msg.header.stamp
    except AttributeError:
        raise ValueError(f"message has no header.stamp ({type(msg).__name__})") from None
    return time_to_ns(stamp)


# ------------------------------------------------------------------------------------------ encode
def state_to_msg(x: Sequence[float], stamp_ns: int, frame_id: str = DEFAULT_FRAME) -> JointTrajectory:
    """Ego state (4,) [s, v, a, j] -> JointTrajectory with one point at time_from_start 0."""
    arr = _check_finite("ego_state", np.asarray(x, dtype=np.float64).reshape(-1))
    if arr.shape != (4,):
        raise ValueError(f"ego_state: expected 4 values [s, v, a, j], got {arr.shape[0]}")
    return _traj(JOINT, stamp_ns, frame_id, [_point(0, 1.0, arr[0], arr[1], arr[2], arr[3])])


def lead_to_msg(lead: Optional[np.ndarray], stamp_ns: int, t_d: float,
                frame_id: str = DEFAULT_FRAME) -> JointTrajectory:
    """Lead prediction (N+1, 3) [s, v, a] -> JointTrajectory; ``None`` (no lead) -> zero points."""
    if lead is None:
        return _traj(JOINT, stamp_ns, frame_id, [])
    lead = _check_finite("lead_prediction", lead)
    if lead.ndim != 2 or lead.shape[1] != 3:
        raise ValueError(f"lead_prediction: expected shape (N+1, 3), got {lead.shape}")
    return _traj(JOINT, stamp_ns, frame_id, [_point(k, t_d, r[0], r[1], r[2], None) for k, r in enumerate(lead)])


def plan_to_msgs(plan: Plan, stamp_ns: int, t_d: float,
                 frame_id: str = DEFAULT_FRAME) -> tuple[JointTrajectory, JointTrajectory]:
    """Plan -> (plan trajectory with N+1 points [s, v, a, j], controls trajectory with N snap points)."""
    X, U = plan.states, plan.controls
    if not (np.all(np.isfinite(X)) and np.all(np.isfinite(U))):
        raise ValueError("plan: contains NaN or Inf")  # Plan forbids it; checked again before publishing
    traj = _traj(JOINT, stamp_ns, frame_id, [_point(k, t_d, *row) for k, row in enumerate(X.tolist())])
    ctrl = _traj(SNAP_JOINT, stamp_ns, frame_id,
                 [JointTrajectoryPoint(positions=[u], time_from_start=s_to_duration(k * t_d))
                  for k, u in enumerate(U.tolist())])
    return traj, ctrl


def check_plan_shape(plan: Plan, horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """(states, controls) of a plan for ``horizon`` stages; ValueError for another shape or NaN/Inf."""
    X, U = plan.states, plan.controls
    if X.shape != (horizon + 1, 4) or U.shape != (horizon,):
        raise ValueError(f"plan: expected states ({horizon + 1}, 4) and controls ({horizon},), "
                         f"got {X.shape}, {U.shape}")
    if not (np.all(np.isfinite(X)) and np.all(np.isfinite(U))):
        raise ValueError("plan: contains NaN or Inf")
    return X, U


# ------------------------------------------------------------------------------------------ decode
def _points(msg: Any, what: str, joint: str) -> list:
    try:
        names = list(msg.joint_names)
        points = list(msg.points)
    except (AttributeError, TypeError):
        raise ValueError(f"{what}: not a trajectory_msgs/JointTrajectory ({type(msg).__name__})") from None
    if names != [joint]:
        raise ValueError(f"{what}: joint_names must be [{joint!r}], got {names!r}")
    return points


def _field(what: str, k: int, point: Any, name: str, optional: bool = False) -> Optional[float]:
    values = getattr(point, name, None)
    n = 0 if values is None else len(values)
    if n == 0 and optional:
        return None
    if values is None or n != 1:
        raise ValueError(f"{what}: point {k} {name} must have exactly 1 value, got {n}")
    value = float(values[0])
    if not math.isfinite(value):
        raise ValueError(f"{what}: point {k} {name} is NaN or Inf")
    return value


def _times(what: str, points: list) -> np.ndarray:
    t = np.array([duration_to_s(p.time_from_start) for p in points], dtype=np.float64)
    if t.size and t[0] < 0:
        raise ValueError(f"{what}: time_from_start must start at >= 0")
    if np.any(np.diff(t) <= 0):
        k = int(np.argmax(np.diff(t) <= 0)) + 1
        raise ValueError(f"{what}: time_from_start is not strictly increasing (point {k})")
    return t


def _read_rows(what: str, points: list, jerk: bool) -> np.ndarray:
    rows = []
    for k, p in enumerate(points):
        row = [_field(what, k, p, "positions"), _field(what, k, p, "velocities"), _field(what, k, p, "accelerations")]
        if jerk:
            j = _field(what, k, p, "effort", optional=True)
            row.append(0.0 if j is None else j)
        rows.append(row)
    return np.array(rows, dtype=np.float64).reshape(len(points), 4 if jerk else 3)


def msg_to_state(msg: Any) -> tuple[np.ndarray, int]:
    """Ego-state JointTrajectory -> (x (4,) [s, v, a, j], stamp ns). Unknown jerk (empty effort) -> 0."""
    points = _points(msg, "ego_state", JOINT)
    if len(points) != 1:
        raise ValueError(f"ego_state: expected exactly 1 point, got {len(points)}")
    stamp = msg_stamp_ns(msg)
    x = _read_rows("ego_state", points, jerk=True)[0]
    if x[1] < 0:
        raise ValueError(f"ego_state: speed must be >= 0, got {x[1]}")
    return x, stamp


def msg_to_lead(msg: Any, horizon: int, t_d: float) -> tuple[Optional[np.ndarray], int]:
    """Lead-prediction JointTrajectory -> ((horizon+1, 3) [s, v, a] or None for zero points, stamp ns).

    Points must sit on the stage grid ``k * t_d`` (k = 0..horizon). A prediction on another strictly
    increasing time grid that covers [0, horizon * t_d] is linearly interpolated onto the stage grid.
    """
    points = _points(msg, "lead_prediction", JOINT)
    stamp = msg_stamp_ns(msg)
    if not points:
        return None, stamp
    rows = _read_rows("lead_prediction", points, jerk=False)
    if np.any(rows[:, 1] < 0):
        raise ValueError("lead_prediction: speed must be >= 0")
    t = _times("lead_prediction", points)
    grid = np.arange(horizon + 1) * t_d
    if len(points) == horizon + 1 and np.allclose(t, grid, rtol=0.0, atol=_T_TOL):
        return rows, stamp
    if len(points) >= 2 and t[0] <= _T_TOL and t[-1] >= grid[-1] - _T_TOL:
        return np.stack([np.interp(grid, t, rows[:, c]) for c in range(3)], axis=1), stamp
    raise ValueError(f"lead_prediction: expected {horizon + 1} points at k*{t_d:g} s (or a time grid covering "
                     f"[0, {grid[-1]:g}] s), got {len(points)} points over [{t[0]:g}, {t[-1]:g}] s")


def msg_to_plan_states(msg: Any) -> tuple[np.ndarray, int]:
    """Plan JointTrajectory -> (states (N+1, 4) [s, v, a, j], stamp ns)."""
    points = _points(msg, "plan", JOINT)
    if len(points) < 2:
        raise ValueError(f"plan: expected N+1 >= 2 points, got {len(points)}")
    _times("plan", points)
    return _read_rows("plan", points, jerk=True), msg_stamp_ns(msg)


def msg_to_controls(msg: Any) -> tuple[np.ndarray, int]:
    """Controls JointTrajectory (joint ``snap``) -> (U (N,), stamp ns)."""
    points = _points(msg, "controls", SNAP_JOINT)
    if not points:
        raise ValueError("controls: expected N >= 1 points, got 0")
    _times("controls", points)
    u = np.array([_field("controls", k, p, "positions") for k, p in enumerate(points)], dtype=np.float64)
    return u, msg_stamp_ns(msg)
