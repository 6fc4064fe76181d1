"""Value types exchanged between planners, simulators, adapters and nodes.

Arrays are float64 numpy arrays in SI units. Every constructor validates its input and raises
``ValueError`` naming the offending field, so nothing invalid reaches a solver.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any, Optional, Sequence, Union

import numpy as np

ArrayLike = Union[np.ndarray, Sequence[float]]


def _finite_array(name: str, value: Any, shape: tuple[Optional[int], ...]) -> np.ndarray:
    """Convert to a float64 array of the given shape (None = any length) or raise ValueError."""
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: not a numeric array ({exc})") from None
    if arr.ndim != len(shape) or any(s is not None and s != d for s, d in zip(shape, arr.shape)):
        want = "(" + ", ".join("n" if s is None else str(s) for s in shape) + ")"
        raise ValueError(f"{name}: expected shape {want}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: contains NaN or Inf")
    return arr


@dataclasses.dataclass(frozen=True)
class SpeedLimit:
    """Piecewise-constant speed limit along s: ``v_max_1`` for s < ``s_change``, ``v_max_2`` after.

    ``s_change = inf`` (or ``v_max_1 == v_max_2``) means no change ahead.
    """

    v_max_1: float
    v_max_2: float
    s_change: float = math.inf

    def __post_init__(self) -> None:
        for name in ("v_max_1", "v_max_2"):
            value = getattr(self, name)
            if not isinstance(value, (int, float, np.floating, np.integer)) or not math.isfinite(value) or value <= 0:
                raise ValueError(f"speed_limit.{name} must be a finite number > 0, got {value!r}")
            object.__setattr__(self, name, float(value))
        sc = self.s_change
        if not isinstance(sc, (int, float, np.floating, np.integer)) or math.isnan(sc) or sc == -math.inf:
            raise ValueError(f"speed_limit.s_change must be a finite number or +inf, got {sc!r}")
        object.__setattr__(self, "s_change", float(sc))

    @property
    def has_change(self) -> bool:
        """True when a different limit starts at a finite position."""
        return math.isfinite(self.s_change) and self.v_max_1 != self.v_max_2

    def at(self, s: ArrayLike) -> np.ndarray:
        """The limit in force at position(s) s (the paper's v_max(s))."""
        s = np.asarray(s, dtype=np.float64)
        return np.where(s < self.s_change, self.v_max_1, self.v_max_2)

    def as_tuple(self) -> tuple[float, float, float]:
        return (self.v_max_1, self.v_max_2, self.s_change)

    @classmethod
    def coerce(cls, value: Any) -> "SpeedLimit":
        """Accept a SpeedLimit, a 2-tuple (v_max_1, v_max_2 with no change) or a 3-tuple."""
        if isinstance(value, SpeedLimit):
            return value
        try:
            items = [float(v) for v in value]
        except (TypeError, ValueError):
            raise ValueError(f"speed_limit must be (v_max_1, v_max_2, s_change), got {value!r}") from None
        if len(items) == 3:
            return cls(*items)
        raise ValueError(f"speed_limit must have 3 entries (v_max_1, v_max_2, s_change), got {len(items)}")


@dataclasses.dataclass(frozen=True)
class LeadPrediction:
    """Predicted rear of the lead vehicle per stage: (N+1, 3) array of [s, v, a]."""

    states: np.ndarray

    def __post_init__(self) -> None:
        arr = _finite_array("lead", self.states, (None, 3))
        if arr.shape[0] < 1:
            raise ValueError("lead: needs at least one point")
        if np.any(arr[:, 1] < 0.0):
            raise ValueError("lead: speed (column 1) must be >= 0")
        arr.setflags(write=False)
        object.__setattr__(self, "states", arr)


@dataclasses.dataclass(frozen=True, eq=False)
class PlanningProblem:
    """One planning query.

    x0: (4,) ego [s, v, a, j]; lead: (N+1, 3) predicted lead rear [s, v, a] or None (no lead);
    speed_limit: ``SpeedLimit`` or (v_max_1, v_max_2, s_change).
    """

    x0: np.ndarray
    lead: Optional[np.ndarray] = None
    speed_limit: Any = (36.0, 36.0, math.inf)

    def __post_init__(self) -> None:
        x0 = _finite_array("x0", self.x0, (4,))
        if x0[1] < 0.0:
            raise ValueError(f"x0: speed x0[1] must be >= 0, got {x0[1]}")
        x0.setflags(write=False)
        object.__setattr__(self, "x0", x0)
        if self.lead is not None:
            lead = LeadPrediction(self.lead).states
            object.__setattr__(self, "lead", lead)
        object.__setattr__(self, "speed_limit", SpeedLimit.coerce(self.speed_limit))

    @classmethod
    def _derived(cls, x0: np.ndarray, lead: Optional[np.ndarray], speed_limit: SpeedLimit) -> "PlanningProblem":
        """A problem made from the validated, read-only ``x0`` and ``lead`` of another one (an
        equivalent form of it: ``canonical.canonical_problem``), without validating them again
        (~30 us per learned plan on this machine); ``speed_limit`` is a validated ``SpeedLimit``."""
        problem = object.__new__(cls)
        object.__setattr__(problem, "x0", x0)
        object.__setattr__(problem, "lead", lead)
        object.__setattr__(problem, "speed_limit", speed_limit)
        return problem

    def check_horizon(self, horizon: int) -> None:
        """Raise ValueError if the lead prediction does not have ``horizon + 1`` points."""
        if self.lead is not None and self.lead.shape[0] != horizon + 1:
            raise ValueError(f"lead: expected {horizon + 1} points (horizon + 1), got {self.lead.shape[0]}")


@dataclasses.dataclass(frozen=True)
class PlanStatus:
    """What a planner says about one plan.

    ``success`` is False whenever the plan is not the planner's proper answer (fallback used, or an
    unavoidable constraint violation); ``message`` says why. ``solve_time_s`` is wall time of
    ``plan()``; ``iterations`` the solver iterations summed over all convex solves.
    """

    planner: str
    success: bool
    solver_status: str
    solve_time_s: float
    iterations: int = 0
    fallback_used: bool = False
    message: str = ""
    objective: float = math.nan
    max_slack: float = 0.0        # largest safety-distance slack [m] (> 0: the distance is violated)
    max_violation: float = 0.0    # largest violation of a hard row (box, speed limit) [SI units]
    convex_solves: int = 0
    crossing_stage: int = -1
    globally_optimal: bool = False


@dataclasses.dataclass(frozen=True)
class Plan:
    """A planned trajectory: states (N+1, 4) [s, v, a, j] with states[0] == x0, controls (N,) snap."""

    states: np.ndarray
    controls: np.ndarray
    status: PlanStatus

    def __post_init__(self) -> None:
        states = np.asarray(self.states, dtype=np.float64)
        controls = np.asarray(self.controls, dtype=np.float64).reshape(-1)
        if states.ndim != 2 or states.shape[1] != 4 or states.shape[0] != controls.shape[0] + 1:
            raise ValueError(f"Plan: states must be (N+1, 4) and controls (N,), got {states.shape}, {controls.shape}")
        if not (np.all(np.isfinite(states)) and np.all(np.isfinite(controls))):
            raise ValueError("Plan: states/controls contain NaN or Inf")
        states.setflags(write=False)
        controls.setflags(write=False)
        object.__setattr__(self, "states", states)
        object.__setattr__(self, "controls", controls)

    @classmethod
    def _checked(cls, states: np.ndarray, controls: np.ndarray, status: PlanStatus) -> "Plan":
        """A Plan from arrays its producer has already verified: float64 (N+1, 4) and (N,), finite,
        not shared (they are made read-only here). The learned planners check all of that in one C
        call; repeating it in ``__post_init__`` cost ~30 us per plan on this machine."""
        plan = object.__new__(cls)
        states.setflags(write=False)
        controls.setflags(write=False)
        object.__setattr__(plan, "states", states)
        object.__setattr__(plan, "controls", controls)
        object.__setattr__(plan, "status", status)
        return plan

    @property
    def horizon(self) -> int:
        return int(self.controls.shape[0])
