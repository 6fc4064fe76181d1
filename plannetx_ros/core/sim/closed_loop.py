"""The closed loop: per step the current lead (nearest car ahead in the ego lane, so a cut-in changes
it), its forward prediction and the speed limit are observed; the planner's first control is applied
for one step ``t_d`` with the exact dynamics; traffic moves by IDM (ballistic sub-steps). Collisions
and constraint violations are detected and reported as :class:`SimEvent` s.
"""
from __future__ import annotations

import dataclasses
import logging
import math
from typing import Any, Optional

import numpy as np

from ..config import OcpConfig
from ..constraints import safety_distance
from ..dynamics import discrete_matrices
from ..prediction import predict_lead
from ..scenarios.idm import idm_acceleration
from ..scenarios.scenario import Scenario
from ..types import PlanningProblem, SpeedLimit

log = logging.getLogger(__name__)

# Event kinds reported by the simulator.
COLLISION = "collision"
SAFETY_DISTANCE = "safety_distance"
SPEED_LIMIT = "speed_limit"
BOX = "box"            # v, a or j outside the OcpConfig box
LEAD_CHANGE = "lead_change"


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
    """Something the simulator detected after step k (time t [s]): kind, a value (m or m/s...) and text."""

    k: int
    t: float
    kind: str
    value: float
    detail: str


@dataclasses.dataclass
class SimResult:
    """A finished (or interrupted) run: times (K+1,), ego states (K+1, 4), applied controls (K,), gaps
    (K+1,) [m] (inf = no lead), lead names (K+1), events, and per-step planner status (if recorded)."""

    scenario: str
    t: np.ndarray
    ego: np.ndarray
    controls: np.ndarray
    gaps: np.ndarray
    lead_names: list[str]
    events: list[SimEvent]
    statuses: list[Any] = dataclasses.field(default_factory=list)

    @property
    def collided(self) -> bool:
        return any(e.kind == COLLISION for e in self.events)

    def count(self, kind: str) -> int:
        return sum(1 for e in self.events if e.kind == kind)

    def summary(self) -> dict[str, Any]:
        """Flat metrics: steps, collision, min gap [m], max speed-limit excess [m/s], violations, mean |a|, |j|."""
        finite = self.gaps[np.isfinite(self.gaps)]
        excess = [e.value for e in self.events if e.kind == SPEED_LIMIT]
        return {
            "scenario": self.scenario, "steps": int(self.controls.shape[0]), "collision": self.collided,
            "min_gap_m": float(finite.min()) if finite.size else math.inf,
            "max_speed_excess_mps": float(max(excess)) if excess else 0.0,
            "safety_distance_violations": self.count(SAFETY_DISTANCE), "box_violations": self.count(BOX),
            "lead_changes": self.count(LEAD_CHANGE),
            "mean_abs_a": float(np.mean(np.abs(self.ego[:, 2]))), "mean_abs_j": float(np.mean(np.abs(self.ego[:, 3]))),
            "final_s_m": float(self.ego[-1, 0]), "final_v_mps": float(self.ego[-1, 1]),
        }


class ClosedLoopSim:
    """Step-by-step closed loop for one scenario. ``observe()`` then ``step(u0)``, until ``done``.

    Tolerances: a violation counts when it exceeds ``tol_speed`` [m/s], ``tol_box`` (same unit as the
    bound) or ``tol_distance`` [m]. ``substeps``: IDM integration sub-steps per t_d.
    """

    def __init__(self, scenario: Scenario, cfg: Optional[OcpConfig] = None, substeps: int = 4,
                 tol_speed: float = 0.05, tol_box: float = 1e-3, tol_distance: float = 0.1) -> None:
        if not isinstance(substeps, int) or substeps < 1:
            raise ValueError(f"substeps must be an int >= 1, got {substeps!r}")
        self.scenario = scenario
        self.cfg = cfg or OcpConfig()
        self.substeps = substeps
        self.tol_speed, self.tol_box, self.tol_distance = tol_speed, tol_box, tol_distance
        self.n_steps = scenario.n_steps(self.cfg.t_d)
        self._a_d, self._b_d = discrete_matrices(self.cfg.t_d)
        cars = scenario.cars
        self._names = [c.name for c in cars]
        self._s = np.array([c.s0 for c in cars], dtype=np.float64)
        self._v = np.array([c.v0 for c in cars], dtype=np.float64)
        self._a = np.zeros(len(cars))
        self._len = np.array([c.length for c in cars], dtype=np.float64)
        self._in_ego_lane = np.array([c.lane == "ego" for c in cars], dtype=bool)
        self.k = 0
        self.x = np.array(scenario.ego_x0, dtype=np.float64)
        self._t_hist = [0.0]
        self._x_hist = [self.x.copy()]
        self._u_hist: list[float] = []
        self.events: list[SimEvent] = []
        self._accelerations()  # initial IDM accelerations (used by the first prediction)
        name, gap, _ = self._lead()
        self._gap_hist = [gap]
        self._lead_hist = [name]

    # -------------------------------------------------------------------------------- queries
    @property
    def t(self) -> float:
        """Simulated time [s]."""
        return self.k * self.cfg.t_d

    @property
    def done(self) -> bool:
        return self.k >= self.n_steps

    def _lead(self) -> tuple[str, float, int]:
        """(name, bumper gap [m], index) of the nearest ego-lane car whose rear is ahead of the ego's rear."""
        ego_rear = self.x[0] - self.scenario.ego_length
        best, best_i = math.inf, -1
        for i in range(len(self._names)):
            if self._in_ego_lane[i] and self._s[i] > ego_rear and self._s[i] - self.x[0] < best:
                best, best_i = self._s[i] - self.x[0], i
        return (self._names[best_i], float(best), best_i) if best_i >= 0 else ("", math.inf, -1)

    def observe(self) -> Observation:
        """The planner's inputs now: ego state, lead forward prediction (paper method) and speed limit."""
        name, gap, i = self._lead()
        lead = None
        if i >= 0:
            c = self.cfg
            lead = predict_lead(self._s[i], self._v[i], self._a[i], c.horizon, c.t_d, c.t_acc)
        return Observation(self.k, self.t, self.x.copy(), lead, self.scenario.speed_limit, name, gap)

    # -------------------------------------------------------------------------------- dynamics
    def _accelerations(self) -> None:
        t = self.t
        ego_rear = self.x[0] - self.scenario.ego_length
        for i, car in enumerate(self.scenario.cars):
            front = self._s[i] + self._len[i]
            gap, v_leader = None, 0.0
            # Nearest vehicle ahead in the same lane (the ego counts as a vehicle in the ego lane).
            for j in range(len(self._names)):
                if j != i and self._in_ego_lane[j] == self._in_ego_lane[i] and self._s[j] >= front - 1e-9:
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
                self._accelerations()
            for i in range(len(self._names)):
                v, a = self._v[i], self._a[i]
                if v + a * h < 0.0:  # stops within the sub-step: stay at standstill
                    self._s[i] += v * v / (-2.0 * a) if a < 0 else 0.0
                    self._v[i] = 0.0
                else:
                    self._s[i] += v * h + 0.5 * a * h * h
                    self._v[i] = v + a * h

    def step(self, u0: float) -> list[SimEvent]:
        """Apply snap ``u0`` [m/s^4] for one step; returns the events detected in this step."""
        if self.done:
            raise RuntimeError(f"scenario {self.scenario.name} is finished ({self.n_steps} steps)")
        u0 = float(u0)
        if not math.isfinite(u0):
            raise ValueError(f"u0 must be finite, got {u0}")
        prev_lead = self._lead_hist[-1]
        self.x = self._a_d @ self.x + self._b_d * u0
        self._advance_traffic()
        self.k += 1
        for i, car in enumerate(self.scenario.cars):
            if car.cut_in_time is not None and not self._in_ego_lane[i] and self.t >= car.cut_in_time - 1e-9:
                self._in_ego_lane[i] = True
        self._accelerations()
        name, gap, i = self._lead()
        self._t_hist.append(self.t)
        self._x_hist.append(self.x.copy())
        self._u_hist.append(u0)
        self._gap_hist.append(gap)
        self._lead_hist.append(name)
        new = self._check(name, gap, i, prev_lead)
        self.events.extend(new)
        for e in new:
            log.debug("%s: %s", self.scenario.name, e.detail)
        return new

    def _check(self, name: str, gap: float, i: int, prev_lead: str) -> list[SimEvent]:
        c, x, k, t = self.cfg, self.x, self.k, self.t
        ev: list[SimEvent] = []
        if name != prev_lead:
            ev.append(SimEvent(k, t, LEAD_CHANGE, gap, f"lead changed from {prev_lead or 'none'} to {name or 'none'}"))
        if i >= 0:
            if gap <= 0.0:
                ev.append(SimEvent(k, t, COLLISION, gap, f"collision with {name} (gap {gap:.2f} m)"))
            else:
                need = safety_distance(c, x[1], self._v[i])
                if gap < need - self.tol_distance:
                    ev.append(SimEvent(k, t, SAFETY_DISTANCE, need - gap,
                                       f"gap {gap:.2f} m < safety distance {need:.2f} m to {name}"))
        limit = float(self.scenario.speed_limit.at(x[0]))
        if x[1] > limit + self.tol_speed:
            ev.append(SimEvent(k, t, SPEED_LIMIT, x[1] - limit, f"v {x[1]:.2f} m/s above limit {limit:.2f} m/s"))
        for idx, (lo, hi, label) in enumerate(((c.v_min, c.v_max, "v"), (c.a_min, c.a_max, "a"), (c.j_min, c.j_max, "j"))):
            val = x[idx + 1]
            excess = max(lo - val, val - hi)
            if excess > self.tol_box:
                ev.append(SimEvent(k, t, BOX, excess, f"{label} = {val:.3f} outside [{lo}, {hi}]"))
        return ev

    def result(self, statuses: Optional[list] = None) -> SimResult:
        """The run so far as a :class:`SimResult`."""
        return SimResult(self.scenario.name, np.array(self._t_hist), np.array(self._x_hist),
                         np.array(self._u_hist, dtype=np.float64), np.array(self._gap_hist),
                         list(self._lead_hist), list(self.events), list(statuses or []))


def run_closed_loop(scenario: Scenario, planner: Any, cfg: Optional[OcpConfig] = None, **sim_kwargs: Any) -> SimResult:
    """Run ``planner`` (a core ``Planner``) on ``scenario`` to the end; the planner is reset first."""
    sim = ClosedLoopSim(scenario, cfg or planner.config, **sim_kwargs)
    planner.reset()
    statuses = []
    while not sim.done:
        plan = planner.plan(sim.observe().problem())
        statuses.append(plan.status)
        sim.step(plan.controls[0])
    return sim.result(statuses)
