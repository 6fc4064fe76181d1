"""The scenario types every scenario source produces and the simulator consumes (one definition).

Positions are along the ego lane in m (road frame, s measured along the lane): the ego's ``s`` is its
front bumper, a traffic car's ``s`` its rear bumper. Two kinds of traffic car:

- reactive (synthetic scenarios): driven by the intelligent driver model from ``s0``/``v0``, in the
  ego lane or the adjacent one, optionally entering (``cut_in_time``) or leaving (``cut_out_time``)
  the ego lane;
- recorded (CommonRoad files, non-reactive): ``track`` gives its position, speed, acceleration and
  ego-lane membership at sampled times; the simulator interpolates the track and ignores the IDM.
  A recorded follower can therefore drive into the ego (the benchmark classifies that separately).
"""
from __future__ import annotations

import dataclasses
import math
from typing import Optional

import numpy as np

from ..types import SpeedLimit
from .idm import IdmParams

LANES = ("ego", "adjacent")


@dataclasses.dataclass(frozen=True, eq=False)
class RecordedTrack:
    """A recorded car's motion: times ``t`` (M,) [s from the scenario start, strictly increasing],
    rear position ``s`` (M,) [m along the ego lane], speed ``v`` (M,) [m/s, >= 0], acceleration
    ``a`` (M,) [m/s^2] and ``in_ego_lane`` (M,) bool. The car exists only for t in [t[0], t[-1]];
    between samples s, v, a are interpolated linearly and lane membership holds from one sample to
    the next (a lane change happens at a sample)."""

    t: np.ndarray
    s: np.ndarray
    v: np.ndarray
    a: np.ndarray
    in_ego_lane: np.ndarray

    def __post_init__(self) -> None:
        arrays = {}
        for name in ("t", "s", "v", "a"):
            arr = np.array(getattr(self, name), dtype=np.float64).reshape(-1)
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"RecordedTrack.{name} contains NaN or Inf")
            arrays[name] = arr
        lane = np.array(self.in_ego_lane, dtype=bool).reshape(-1)
        m = arrays["t"].shape[0]
        if m < 1 or any(a.shape[0] != m for a in arrays.values()) or lane.shape[0] != m:
            raise ValueError(f"RecordedTrack: t, s, v, a and in_ego_lane need the same length >= 1, got "
                             f"{[a.shape[0] for a in arrays.values()] + [lane.shape[0]]}")
        if m > 1 and not np.all(np.diff(arrays["t"]) > 0):
            raise ValueError("RecordedTrack.t must be strictly increasing")
        if np.any(arrays["v"] < 0):
            raise ValueError("RecordedTrack.v must be >= 0")
        for name, arr in arrays.items():
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        lane.setflags(write=False)
        object.__setattr__(self, "in_ego_lane", lane)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, RecordedTrack):
            return NotImplemented
        return all(np.array_equal(getattr(self, n), getattr(other, n)) for n in ("t", "s", "v", "a", "in_ego_lane"))

    __hash__ = None  # type: ignore[assignment]

    def present(self, t: float) -> bool:
        """Whether the car is in the scene at time t [s]."""
        return bool(self.t[0] - 1e-9 <= t <= self.t[-1] + 1e-9)

    def state_at(self, t: float) -> tuple[float, float, float, bool]:
        """(s [m], v [m/s], a [m/s^2], in the ego lane) at time t [s] (clamped to the recorded span)."""
        s = float(np.interp(t, self.t, self.s))
        v = max(0.0, float(np.interp(t, self.t, self.v)))
        a = float(np.interp(t, self.t, self.a))
        i = int(np.searchsorted(self.t, t + 1e-9, side="right")) - 1
        return s, v, a, bool(self.in_ego_lane[max(i, 0)])


@dataclasses.dataclass(frozen=True)
class TrafficCar:
    """A traffic car. ``s0`` rear bumper [m], ``v0`` [m/s], ``length`` [m], ``lane`` 'ego' or 'adjacent';
    ``v_des_schedule``: ((t [s], v_des [m/s]), ...) changes of the IDM desired speed; ``cut_in_time`` [s]:
    when an 'adjacent' car moves into the ego lane (None = never); ``cut_out_time`` [s]: when an 'ego'-lane
    car leaves it (None = never); ``obeys_speed_limit``: the IDM desired speed is capped by the speed
    limit at the car's position; ``track``: a recorded, non-reactive motion (then ``s0``, ``v0`` and
    ``lane`` are its first sample and the IDM fields are unused)."""

    name: str
    s0: float
    v0: float
    idm: IdmParams = IdmParams()
    length: float = 4.5
    lane: str = "ego"
    v_des_schedule: tuple[tuple[float, float], ...] = ()
    cut_in_time: Optional[float] = None
    obeys_speed_limit: bool = True
    cut_out_time: Optional[float] = None
    track: Optional[RecordedTrack] = None

    def __post_init__(self) -> None:
        if self.lane not in LANES:
            raise ValueError(f"TrafficCar.lane must be one of {LANES}, got {self.lane!r}")
        for name in ("s0", "v0", "length"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"TrafficCar.{name} must be finite")
        if self.v0 < 0 or self.length <= 0:
            raise ValueError("TrafficCar.v0 must be >= 0 and TrafficCar.length > 0")
        if self.cut_in_time is not None and self.lane != "adjacent":
            raise ValueError("TrafficCar.cut_in_time needs lane='adjacent'")
        if self.cut_out_time is not None and self.lane != "ego":
            raise ValueError("TrafficCar.cut_out_time needs lane='ego'")

    @property
    def recorded(self) -> bool:
        """True for a non-reactive recorded car (``track`` set)."""
        return self.track is not None

    def v_des_at(self, t: float) -> float:
        """Desired speed in force at time t [s]."""
        v = self.idm.v_des
        for t_change, v_new in self.v_des_schedule:
            if t >= t_change:
                v = v_new
        return v


@dataclasses.dataclass(frozen=True)
class Scenario:
    """One closed-loop scenario: ego start state ``ego_x0`` [s, v, a, j], traffic ``cars``, the speed
    limit, and ``duration_s``. ``name`` = ``"<kind>_<seed>"`` for synthetic scenarios, the file's
    benchmark id for CommonRoad ones; ``source`` says where it came from ('synthetic' or a file path);
    ``ego_track``: the recorded motion of the vehicle the ego replaces (None for synthetic scenarios)."""

    name: str
    kind: str
    seed: int
    duration_s: float
    ego_x0: tuple[float, float, float, float]
    cars: tuple[TrafficCar, ...]
    speed_limit: SpeedLimit
    ego_length: float = 4.5
    description: str = ""
    source: str = "synthetic"
    ego_track: Optional[RecordedTrack] = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.duration_s) and self.duration_s > 0):
            raise ValueError(f"Scenario.duration_s must be > 0, got {self.duration_s}")
        if len(self.ego_x0) != 4 or not all(math.isfinite(v) for v in self.ego_x0) or self.ego_x0[1] < 0:
            raise ValueError(f"Scenario.ego_x0 must be 4 finite values with v >= 0, got {self.ego_x0}")
        names = [c.name for c in self.cars]
        if len(set(names)) != len(names):
            raise ValueError(f"Scenario.cars: duplicate names {names}")

    def n_steps(self, t_d: float) -> int:
        """Number of control steps of length t_d that cover the duration."""
        return int(math.ceil(self.duration_s / t_d - 1e-9))
