"""ROS-free parts of the scenario player: its configuration and the control it applies per step."""
from __future__ import annotations

import dataclasses
import math
from typing import Optional

import numpy as np

from ..config import OcpConfig
from ..planners.fallback import braking_plan
from ..scenarios import SCENARIO_KINDS, parse_scenario

PLAYER_MODES = ("lockstep", "realtime")


@dataclasses.dataclass(frozen=True)
class PlayerConfig:
    """Scenario-player behaviour.

    scenario: a kind of ``SCENARIO_KINDS`` or ``<kind>_<seed>``; seed (>= 0); mode 'lockstep' (wait
    for the plan with the step's stamp) or 'realtime' (tick at ``rate_hz`` on the wall clock, use the
    latest plan); rate_hz: 0 = 1 / t_d; plan_timeout_s [s, wall]: lockstep wait per try;
    plan_retries: re-publications of a step before the braking control is applied; min_step_period_s
    [s, wall]: lockstep pacing (0 = as fast as plans come); wait_for_subscribers: start once this many
    subscribers see ``scenario/ego_state``; wait_for_logger: also wait until the logger reports every
    recorded topic connected; wait_for_planner_s: give up waiting after this (then start);
    start_time_s [s]: simulated time of step 0; exit_on_done: the process exits when the scenario ends.
    """

    scenario: str = "braking"
    seed: int = 0
    mode: str = "lockstep"
    rate_hz: float = 0.0
    plan_timeout_s: float = 1.0
    plan_retries: int = 2
    min_step_period_s: float = 0.0
    wait_for_subscribers: int = 1
    wait_for_logger: bool = False
    wait_for_planner_s: float = 30.0
    start_time_s: float = 0.0
    exit_on_done: bool = False
    frame_id: str = "road"

    def __post_init__(self) -> None:
        if self.mode not in PLAYER_MODES:
            raise ValueError(f"mode: {self.mode!r} is not one of {PLAYER_MODES}")
        for name in ("seed", "plan_retries", "wait_for_subscribers"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ValueError(f"{name}: must be an int >= 0, got {v!r}")
        for name, lo, hi in (("rate_hz", 0.0, 1000.0), ("plan_timeout_s", 1e-3, 3600.0),
                             ("min_step_period_s", 0.0, 10.0), ("wait_for_planner_s", 0.0, 3600.0),
                             ("start_time_s", 0.0, 1e9)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (lo <= v <= hi):
                raise ValueError(f"{name}: must be a number in [{lo}, {hi}], got {v!r}")
            object.__setattr__(self, name, float(v))
        if not self.frame_id:
            raise ValueError("frame_id: must not be empty")
        try:
            parse_scenario(self.scenario, None)
        except ValueError:
            raise ValueError(f"scenario: unknown scenario {self.scenario!r}; valid: "
                             f"{', '.join(SCENARIO_KINDS)} (optionally '<kind>_<seed>')") from None

    def make(self, cfg: OcpConfig):
        """The Scenario (seed from the name if it carries one, else ``seed``)."""
        if self.scenario in SCENARIO_KINDS:
            return parse_scenario(self.scenario, self.seed, cfg)
        return parse_scenario(self.scenario, None, cfg)


def control_at(controls: Optional[np.ndarray], plan_stamp_ns: Optional[int], now_ns: int,
               t_d: float) -> Optional[float]:
    """Control of a plan (U (N,), stamp) to apply at ``now_ns``: U[i] with i = round((now - stamp) / t_d),
    or None when there is no plan or it does not cover now."""
    if controls is None or plan_stamp_ns is None:
        return None
    i = int(round((now_ns - plan_stamp_ns) * 1e-9 / t_d))
    if 0 <= i < len(controls):
        return float(controls[i])
    return None


def braking_control(cfg: OcpConfig, x0: np.ndarray) -> float:
    """First control of the core braking plan from x0 (used when no plan arrives)."""
    _, u = braking_plan(cfg, x0)
    return float(u[0]) if math.isfinite(u[0]) else 0.0
