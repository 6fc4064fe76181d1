"""The closed loop: per step the current lead (nearest car ahead in the ego lane, so cut-ins and cut-outs
change it), its forward prediction and the speed limit are observed; the planner's first control is
applied for one step ``t_d`` with the exact dynamics; traffic moves. Collisions and constraint violations
are detected and reported as :class:`SimEvent` s.

Traffic: reactive cars follow the IDM (ballistic sub-steps), with every car present in their lane as a
possible leader (the ego and recorded cars included); recorded cars (``TrafficCar.track``) are
interpolated from their track, are in the scene only while ``track.present(t)`` and take their lane
membership from the track (non-reactive: they do not see the ego). ``cut_in_time`` moves an adjacent car
into the ego lane, ``cut_out_time`` moves an ego-lane car out of it.

The simulator never dies on a planner's output:

- a control that would drive the ego below v = 0 within the step stops it where v reaches 0 (state
  [s_stop, 0, 0, 0], a ``v_negative`` event); a rounding-size negative speed (> -``V_NEG_TOL``) is
  set to 0 without an event;
- :func:`run_closed_loop` counts a planner exception or a non-finite control as a ``planner_error``
  event and applies the braking control (``core/planners/fallback.py:braking_plan``) for that step.

Collision classes (event ``collision`` with ``collision_class``), each car counted once, in the class of
its first contact:

- ``cut_in``: the ego's front reaches the rear of its lead, and that car entered the ego lane less than
  ``SimConfig.cut_in_window_s`` (default 3 s) before; within that window the gap the car cut into, not
  the ego's following, decides whether a collision is avoidable;
- ``front``: the same with a car that has been in the ego lane longer (a lead the ego followed);
- ``from_behind``: the front of an ego-lane car behind the ego reaches the ego's rear (a recorded,
  non-reactive follower; IDM cars brake for the ego).
"""
from __future__ import annotations

import dataclasses
import logging
import math
import time
from typing import Any, Optional

import numpy as np

from ..config import OcpConfig
from ..constraints import HARD_TOL, SLACK_TOL, SPEED_LIMIT_TOL, safety_distance
from ..dynamics import discrete_matrices
from ..planners.fallback import braking_plan
from ..prediction import predict_lead
from ..scenarios.idm import idm_acceleration
from ..scenarios.scenario import Scenario
from ..types import PlanningProblem, PlanStatus, SpeedLimit

log = logging.getLogger(__name__)

# Event kinds reported by the simulator.
COLLISION = "collision"
SAFETY_DISTANCE = "safety_distance"
SPEED_LIMIT = "speed_limit"
BOX = "box"            # v, a or j outside the OcpConfig box
LEAD_CHANGE = "lead_change"
V_NEGATIVE = "v_negative"        # the control would have reversed the ego: stopped at v = 0
PLANNER_ERROR = "planner_error"  # the planner raised or returned a non-finite control: braking applied

COLLISION_CLASSES = ("front", "cut_in", "from_behind")
V_NEG_TOL = 1e-6   # m/s: a negative speed smaller than this is rounding, set to 0 silently
_STOP_GRID = 16    # sub-intervals of a step searched for the first v = 0 crossing


@dataclasses.dataclass(frozen=True)
class SimConfig:
    """Simulator settings: ``substeps`` IDM integration sub-steps per t_d (int >= 1); a violation counts
    when it exceeds ``tol_speed`` [m/s], ``tol_box`` (unit of the bound) or ``tol_distance`` [m];
    ``cut_in_window_s`` [s]: a collision with a car that entered the ego lane less than this long before
    is a ``cut_in`` collision, otherwise ``front``."""

    substeps: int = 4
    tol_speed: float = SPEED_LIMIT_TOL   # the plan check's tolerances (core/constraints.py)
    tol_box: float = HARD_TOL
    tol_distance: float = SLACK_TOL
    cut_in_window_s: float = 3.0

    def __post_init__(self) -> None:
        if isinstance(self.substeps, bool) or not isinstance(self.substeps, int) or self.substeps < 1:
            raise ValueError(f"substeps must be an int >= 1, got {self.substeps!r}")
        for name in ("tol_speed", "tol_box", "tol_distance", "cut_in_window_s"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise ValueError(f"SimConfig.{name} must be a finite number >= 0, got {value!r}")


@dataclasses.dataclass(frozen=True)
class Observation:
    """What the planner sees at step k (time t = k t_d [s]): ego x0 (4,), lead prediction (N+1, 3) or
    None, the speed limit, the lead's name ('' = none) and the current bumper gap [m] (inf = none)."""

    k: int
    t: float
    x0: np.ndarray
    lead: Optional[np.ndarray]
    speed_limit: SpeedLimit
    lead_name: str
    gap: float

    def problem(self) -> PlanningProblem:
        return PlanningProblem(self.x0, self.lead, self.speed_limit)


@dataclasses.dataclass(frozen=True)
class SimEvent:
    """Something the simulator detected after step k (time t [s]): kind, a value (m or m/s...) and text;
    for collisions also the other car and the class (``COLLISION_CLASSES``)."""

    k: int
    t: float
    kind: str
    value: float
    detail: str
    car: str = ""
    collision_class: str = ""


@dataclasses.dataclass
class SimResult:
    """A finished (or interrupted) run: times (K+1,), ego states (K+1, 4), applied controls (K,), gaps
    (K+1,) [m] (inf = no lead), lead names (K+1), events, per-step planner status (if recorded), the lead's
    rear state [s, v, a] (K+1, 3) (NaN rows = no lead), the safety distance to it (K+1,) [m] (NaN = no
    lead) and the speed limit at the ego's position (K+1,) [m/s]."""

    scenario: str
    t: np.ndarray
    ego: np.ndarray
    controls: np.ndarray
    gaps: np.ndarray
    lead_names: list[str]
    events: list[SimEvent]
    statuses: list[Any] = dataclasses.field(default_factory=list)
    lead_states: Optional[np.ndarray] = None
    safety_distances: Optional[np.ndarray] = None
    speed_limits: Optional[np.ndarray] = None

    @property
    def collided(self) -> bool:
        return any(e.kind == COLLISION for e in self.events)

    def count(self, kind: str) -> int:
        return sum(1 for e in self.events if e.kind == kind)

    def collisions_by_class(self) -> dict[str, int]:
        """Class -> number of distinct cars collided with (each car in the class of its first contact)."""
        first: dict[str, str] = {}
        for e in self.events:
            if e.kind == COLLISION and e.car not in first:
                first[e.car] = e.collision_class or "front"
        return {c: sum(1 for v in first.values() if v == c) for c in COLLISION_CLASSES}

    def summary(self) -> dict[str, Any]:
        """Flat metrics: steps, collision, min gap [m], max speed-limit excess [m/s], violations, mean |a|, |j|."""
        finite = self.gaps[np.isfinite(self.gaps)]
        excess = [e.value for e in self.events if e.kind == SPEED_LIMIT]
        by_class = self.collisions_by_class()
        return {
            "scenario": self.scenario, "steps": int(self.controls.shape[0]), "collision": self.collided,
            "collisions_front": by_class["front"], "collisions_cut_in": by_class["cut_in"],
            "collisions_from_behind": by_class["from_behind"],
            "min_gap_m": float(finite.min()) if finite.size else math.inf,
            "max_speed_excess_mps": float(max(excess)) if excess else 0.0,
            "safety_distance_violations": self.count(SAFETY_DISTANCE), "box_violations": self.count(BOX),
            "lead_changes": self.count(LEAD_CHANGE), "v_negative": self.count(V_NEGATIVE),
            "planner_errors": self.count(PLANNER_ERROR),
            "mean_abs_a": float(np.mean(np.abs(self.ego[:, 2]))), "mean_abs_j": float(np.mean(np.abs(self.ego[:, 3]))),
            "final_s_m": float(self.ego[-1, 0]), "final_v_mps": float(self.ego[-1, 1]),
        }


class ClosedLoopSim:
    """Step-by-step closed loop for one scenario. ``observe()`` then ``step(u0)`` (or
    ``step_braking(reason)``), until ``done``. Settings: ``sim_cfg`` (a :class:`SimConfig`) or its fields
    as keyword arguments (``substeps``, ``tol_speed``, ``tol_box``, ``tol_distance``, ``cut_in_window_s``).
    """

    def __init__(self, scenario: Scenario, cfg: Optional[OcpConfig] = None, sim_cfg: Optional[SimConfig] = None,
                 **sim_kwargs: Any) -> None:
        if sim_cfg is None:
            sim_cfg = SimConfig(**sim_kwargs)
        elif sim_kwargs:
            raise ValueError(f"give either sim_cfg or its fields, not both ({sorted(sim_kwargs)})")
        self.sim_cfg = sim_cfg
        self.scenario = scenario
        self.cfg = cfg or OcpConfig()
        self.substeps = sim_cfg.substeps
        self.tol_speed, self.tol_box, self.tol_distance = sim_cfg.tol_speed, sim_cfg.tol_box, sim_cfg.tol_distance
        self.n_steps = scenario.n_steps(self.cfg.t_d)
        self._a_d, self._b_d = discrete_matrices(self.cfg.t_d)
        cars = scenario.cars
        self._names = [c.name for c in cars]
        self._tracks = [c.track for c in cars]
        self._reactive = [c.track is None for c in cars]
        self._s = np.array([c.s0 for c in cars], dtype=np.float64)
        self._v = np.array([c.v0 for c in cars], dtype=np.float64)
        self._a = np.zeros(len(cars))
        self._len = np.array([c.length for c in cars], dtype=np.float64)
        self._in_ego_lane = np.array([c.lane == "ego" for c in cars], dtype=bool)
        self._present = np.ones(len(cars), dtype=bool)
        self._entered_t = np.full(len(cars), -math.inf)  # when each car last entered the ego lane
        self._collided: dict[str, str] = {}
        self.k = 0
        self.x = np.array(scenario.ego_x0, dtype=np.float64)
        self._sync_recorded(0.0, initial=True)
        self._t_hist = [0.0]
        self._x_hist = [self.x.copy()]
        self._u_hist: list[float] = []
        self.events: list[SimEvent] = []
        self._accelerations()  # initial IDM accelerations (used by the first prediction)
        name, gap, i = self._lead()
        self._gap_hist = [gap]
        self._lead_hist = [name]
        self._lead_state_hist = [self._lead_state(i)]
        self._need_hist = [self._need(i)]
        self._limit_hist = [float(self.scenario.speed_limit.at(self.x[0]))]

    # -------------------------------------------------------------------------------- queries
    @property
    def t(self) -> float:
        """Simulated time [s]."""
        return self.k * self.cfg.t_d

    @property
    def done(self) -> bool:
        return self.k >= self.n_steps

    def _lead(self) -> tuple[str, float, int]:
        """(name, bumper gap [m], index) of the nearest present ego-lane car whose rear is ahead of the ego's rear."""
        ego_rear = self.x[0] - self.scenario.ego_length
        best, best_i = math.inf, -1
        for i in range(len(self._names)):
            if self._present[i] and self._in_ego_lane[i] and self._s[i] > ego_rear and self._s[i] - self.x[0] < best:
                best, best_i = self._s[i] - self.x[0], i
        return (self._names[best_i], float(best), best_i) if best_i >= 0 else ("", math.inf, -1)

    def _lead_state(self, i: int) -> tuple[float, float, float]:
        return (float(self._s[i]), float(self._v[i]), float(self._a[i])) if i >= 0 else (math.nan,) * 3

    def _need(self, i: int) -> float:
        return float(safety_distance(self.cfg, self.x[1], self._v[i])) if i >= 0 else math.nan

    def observe(self) -> Observation:
        """The planner's inputs now: ego state, lead forward prediction (paper method) and speed limit."""
        name, gap, i = self._lead()
        lead = None
        if i >= 0:
            c = self.cfg
            lead = predict_lead(self._s[i], self._v[i], self._a[i], c.horizon, c.t_d, c.t_acc)
        return Observation(self.k, self.t, self.x.copy(), lead, self.scenario.speed_limit, name, gap)

    # -------------------------------------------------------------------------------- traffic
    def _sync_recorded(self, t: float, initial: bool = False) -> None:
        """Recorded cars' state, presence and lane at time t [s] (lane entries noted for the cut-in class)."""
        for i, track in enumerate(self._tracks):
            if track is None:
                continue
            present = track.present(t)
            s, v, a, lane = track.state_at(t)
            was = bool(self._present[i] and self._in_ego_lane[i])
            self._s[i], self._v[i], self._a[i] = s, v, a
            self._present[i], self._in_ego_lane[i] = present, lane
            if present and lane and (initial or not was):
                # In the ego lane from the start: followed, never a cut-in; appearing or changing into it
                # later: entered.
                self._entered_t[i] = -math.inf if initial else t

    def _accelerations(self) -> None:
        t = self.t
        ego_rear = self.x[0] - self.scenario.ego_length
        for i, car in enumerate(self.scenario.cars):
            if not self._reactive[i]:
                continue
            front = self._s[i] + self._len[i]
            gap, v_leader = None, 0.0
            # Nearest vehicle ahead in the same lane (the ego and recorded cars count as vehicles too).
            for j in range(len(self._names)):
                if (j != i and self._present[j] and self._in_ego_lane[j] == self._in_ego_lane[i]
                        and self._s[j] >= front - 1e-9):
                    g = self._s[j] - front
                    if gap is None or g < gap:
                        gap, v_leader = g, self._v[j]
            if self._in_ego_lane[i] and ego_rear >= front - 1e-9 and (gap is None or ego_rear - front < gap):
                gap, v_leader = ego_rear - front, self.x[1]
            v_des = car.v_des_at(t)
            if car.obeys_speed_limit:
                v_des = min(v_des, float(self.scenario.speed_limit.at(self._s[i] + self._len[i])))
            self._a[i] = idm_acceleration(car.idm, self._v[i], v_des, gap, v_leader)

    def _advance_traffic(self) -> None:
        h = self.cfg.t_d / self.substeps
        for sub in range(self.substeps):
            if sub:
                self._sync_recorded(self.t + sub * h)
                self._accelerations()
            for i in range(len(self._names)):
                if not self._reactive[i]:
                    continue
                v, a = self._v[i], self._a[i]
                if v + a * h < 0.0:  # stops within the sub-step: stay at standstill
                    self._s[i] += v * v / (-2.0 * a) if a < 0 else 0.0
                    self._v[i] = 0.0
                else:
                    self._s[i] += v * h + 0.5 * a * h * h
                    self._v[i] = v + a * h

    # -------------------------------------------------------------------------------- ego
    def _ego_step(self, u0: float) -> Optional[SimEvent]:
        """Advance the ego by one step of snap u0; stop it at v = 0 if the control would reverse it."""
        x_new = self._a_d @ self.x + self._b_d * u0
        s, v, a, j = self.x
        h = self.cfg.t_d

        def vel(tau):
            return v + a * tau + 0.5 * j * tau * tau + u0 * tau ** 3 / 6.0

        taus = np.linspace(0.0, h, _STOP_GRID + 1)
        vs = vel(taus)
        if np.min(vs[1:]) >= -V_NEG_TOL:
            if x_new[1] < 0.0:
                x_new[1] = 0.0
            self.x = x_new
            return None
        idx = int(np.argmax(vs[1:] < -V_NEG_TOL)) + 1
        lo, hi = taus[idx - 1], taus[idx]
        if vel(lo) <= 0.0:  # already at rest (v = 0 and pushed backwards)
            hi = lo
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if vel(mid) > 0.0:
                lo = mid
            else:
                hi = mid
        tau = hi
        s_stop = s + v * tau + 0.5 * a * tau ** 2 + j * tau ** 3 / 6.0 + u0 * tau ** 4 / 24.0
        self.x = np.array([max(s_stop, s), 0.0, 0.0, 0.0])
        return SimEvent(self.k + 1, (self.k + 1) * h, V_NEGATIVE, float(x_new[1]),
                        f"control {u0:.3g} m/s^4 would drive v to {x_new[1]:.3f} m/s: stopped at v = 0")

    def step(self, u0: float) -> list[SimEvent]:
        """Apply snap ``u0`` [m/s^4] for one step; returns the events detected in this step."""
        if self.done:
            raise RuntimeError(f"scenario {self.scenario.name} is finished ({self.n_steps} steps)")
        u0 = float(u0)
        if not math.isfinite(u0):
            raise ValueError(f"u0 must be finite, got {u0}")
        return self._step(u0, [])

    def step_braking(self, reason: str) -> list[SimEvent]:
        """Apply the braking control (first control of ``braking_plan``) for one step after a planner
        error; records a ``planner_error`` event with ``reason``. Returns the step's events."""
        if self.done:
            raise RuntimeError(f"scenario {self.scenario.name} is finished ({self.n_steps} steps)")
        u0 = self.braking_control()
        ev = SimEvent(self.k + 1, (self.k + 1) * self.cfg.t_d, PLANNER_ERROR, u0, f"{reason}: braking control applied")
        return self._step(u0, [ev])

    def braking_control(self) -> float:
        """The braking plan's first control [m/s^4] from the current ego state."""
        _, u = braking_plan(self.cfg, self.x)
        return float(u[0]) if math.isfinite(u[0]) else 0.0

    def _step(self, u0: float, pre: list[SimEvent]) -> list[SimEvent]:
        prev_lead = self._lead_hist[-1]
        stop_event = self._ego_step(u0)
        self._advance_traffic()
        self.k += 1
        for i, car in enumerate(self.scenario.cars):
            if not self._reactive[i]:
                continue
            if car.cut_in_time is not None and not self._in_ego_lane[i] and self.t >= car.cut_in_time - 1e-9:
                self._in_ego_lane[i] = True
                self._entered_t[i] = self.t
            if car.cut_out_time is not None and self._in_ego_lane[i] and self.t >= car.cut_out_time - 1e-9:
                self._in_ego_lane[i] = False
        self._sync_recorded(self.t)
        self._accelerations()
        name, gap, i = self._lead()
        self._t_hist.append(self.t)
        self._x_hist.append(self.x.copy())
        self._u_hist.append(u0)
        self._gap_hist.append(gap)
        self._lead_hist.append(name)
        self._lead_state_hist.append(self._lead_state(i))
        self._need_hist.append(self._need(i))
        self._limit_hist.append(float(self.scenario.speed_limit.at(self.x[0])))
        new = pre + ([stop_event] if stop_event else []) + self._check(name, gap, i, prev_lead)
        self.events.extend(new)
        for e in new:
            log.debug("%s: %s", self.scenario.name, e.detail)
        return new

    def _collision_class(self, car: str, default: str) -> str:
        if car not in self._collided:
            self._collided[car] = default
        return self._collided[car]

    def _check(self, name: str, gap: float, i: int, prev_lead: str) -> list[SimEvent]:
        c, x, k, t = self.cfg, self.x, self.k, self.t
        ev: list[SimEvent] = []
        if name != prev_lead:
            ev.append(SimEvent(k, t, LEAD_CHANGE, gap, f"lead changed from {prev_lead or 'none'} to {name or 'none'}"))
        if i >= 0:
            if gap <= 0.0:
                recent = t - self._entered_t[i] < self.sim_cfg.cut_in_window_s - 1e-9
                cls = self._collision_class(name, "cut_in" if recent else "front")
                ev.append(SimEvent(k, t, COLLISION, gap, f"{cls} collision with {name} (gap {gap:.2f} m)", name, cls))
            else:
                need = safety_distance(c, x[1], self._v[i])
                if gap < need - self.tol_distance:
                    ev.append(SimEvent(k, t, SAFETY_DISTANCE, need - gap,
                                       f"gap {gap:.2f} m < safety distance {need:.2f} m to {name}"))
        ego_rear = x[0] - self.scenario.ego_length
        for j in range(len(self._names)):
            if j == i or not (self._present[j] and self._in_ego_lane[j]) or self._s[j] > ego_rear:
                continue
            overlap = self._s[j] + self._len[j] - ego_rear
            if overlap >= 0.0:
                cls = self._collision_class(self._names[j], "from_behind")
                ev.append(SimEvent(k, t, COLLISION, -overlap, f"{cls} collision: {self._names[j]} reaches the ego's "
                                   f"rear (overlap {overlap:.2f} m)", self._names[j], cls))
        limit = float(self.scenario.speed_limit.at(x[0]))
        if x[1] > limit + self.tol_speed:
            ev.append(SimEvent(k, t, SPEED_LIMIT, x[1] - limit, f"v {x[1]:.2f} m/s above limit {limit:.2f} m/s"))
        bounds = ((c.v_min, c.v_max, "v"), (c.a_min, c.a_max, "a"), (c.j_min, c.j_max, "j"))
        for idx, (lo, hi, label) in enumerate(bounds):
            val = x[idx + 1]
            excess = max(lo - val, val - hi)
            if excess > self.tol_box:
                ev.append(SimEvent(k, t, BOX, excess, f"{label} = {val:.3f} outside [{lo}, {hi}]"))
        return ev

    def result(self, statuses: Optional[list] = None) -> SimResult:
        """The run so far as a :class:`SimResult`."""
        return SimResult(self.scenario.name, np.array(self._t_hist), np.array(self._x_hist),
                         np.array(self._u_hist, dtype=np.float64), np.array(self._gap_hist),
                         list(self._lead_hist), list(self.events), list(statuses or []),
                         np.array(self._lead_state_hist, dtype=np.float64).reshape(-1, 3),
                         np.array(self._need_hist, dtype=np.float64), np.array(self._limit_hist, dtype=np.float64))


def run_closed_loop(scenario: Scenario, planner: Any, cfg: Optional[OcpConfig] = None, **sim_kwargs: Any) -> SimResult:
    """Run ``planner`` (a core ``Planner``) on ``scenario`` to the end; the planner is reset first.

    A planner that raises (any ``Exception``: a benchmark must survive a broken backend) or returns a
    non-finite first control gets a ``planner_error`` event; that step applies the braking control and
    records a ``PlanStatus`` with ``success=False``, ``fallback_used=True`` and the reason.
    """
    sim = ClosedLoopSim(scenario, cfg or planner.config, **sim_kwargs)
    planner.reset()
    statuses = []
    name = str(getattr(planner, "name", type(planner).__name__))
    while not sim.done:
        t0 = time.perf_counter()
        try:
            plan = planner.plan(sim.observe().problem())
            u0 = float(plan.controls[0])
            if not math.isfinite(u0):
                raise ValueError(f"non-finite first control {u0}")
        except Exception as exc:  # noqa: BLE001 - counted and braked, the scenario continues
            reason = f"planner {name} failed: {type(exc).__name__}: {exc}"
            statuses.append(PlanStatus(planner=name, success=False, solver_status="planner_error",
                                       solve_time_s=time.perf_counter() - t0, fallback_used=True, message=reason))
            sim.step_braking(reason)
            continue
        statuses.append(plan.status)
        sim.step(u0)
    return sim.result(statuses)
