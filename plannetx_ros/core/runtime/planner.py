"""ROS-free runtime pieces of the planner node: a pool of pre-built backends with an atomic switch,
and the input buffer that decides which lead prediction / speed limit a plan uses.

The node (``plannetx_ros.nodes.planner``) only wires these to topics and parameters.
"""
from __future__ import annotations

import dataclasses
import logging
import math
import threading
import time
from typing import Any, Callable, Optional, Sequence

import numpy as np

from ..config import OcpConfig
from ..planners import available_planners, make_planner
from ..planners.fallback import braking_plan
from ..threads import limit_torch_threads
from ..types import Plan, PlanningProblem, PlanStatus, SpeedLimit

log = logging.getLogger(__name__)

STALE_LEAD_POLICIES = ("brake", "drop", "use")
MISSING_LEAD_POLICIES = ("free_road", "brake")


@dataclasses.dataclass(frozen=True)
class PlannerRuntimeConfig:
    """Planner-node behaviour.

    planner: active backend (a name of ``available_planners()``); preload: backends built at start-up
    (empty = all registered); max_input_age_s [s]: a lead prediction / speed limit older than this
    (ego stamp minus input stamp) is stale; stale_lead_policy: 'brake' (publish the braking plan,
    success=false), 'drop' (plan as free road) or 'use' (plan with it anyway); missing_lead_policy:
    'free_road' or 'brake' when no lead prediction was ever received; sync_window_s [s, wall]: how long
    an ego state waits for the lead prediction and speed limit with its own stamp (0 = never wait).
    """

    planner: str = "mpc"
    preload: tuple[str, ...] = ()
    max_input_age_s: float = 0.5
    stale_lead_policy: str = "brake"
    missing_lead_policy: str = "free_road"
    sync_window_s: float = 0.05

    def __post_init__(self) -> None:
        valid = available_planners()
        if self.planner not in valid:
            raise ValueError(f"planner: unknown planner {self.planner!r}; valid planners: {', '.join(valid)}")
        object.__setattr__(self, "preload", tuple(self.preload))
        for name in self.preload:
            if name not in valid:
                raise ValueError(f"preload: unknown planner {name!r}; valid planners: {', '.join(valid)}")
        for name, lo, hi in (("max_input_age_s", 0.0, 3600.0), ("sync_window_s", 0.0, 10.0)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (lo <= v <= hi):
                raise ValueError(f"{name}: must be a number in [{lo}, {hi}], got {v!r}")
            object.__setattr__(self, name, float(v))
        if self.stale_lead_policy not in STALE_LEAD_POLICIES:
            raise ValueError(f"stale_lead_policy: {self.stale_lead_policy!r} is not one of {STALE_LEAD_POLICIES}")
        if self.missing_lead_policy not in MISSING_LEAD_POLICIES:
            raise ValueError(f"missing_lead_policy: {self.missing_lead_policy!r} is not one of {MISSING_LEAD_POLICIES}")


class BackendPool:
    """Backends built ahead of time; ``switch`` swaps the active one atomically.

    The initial backend is built in the constructor (ValueError if it cannot be); the ``preload``
    ones in a background thread. ``ensure(name)`` builds on demand (blocking); ``ready(name)``
    never blocks (it starts a background build), so the planner node's parameter validation accepts a
    switch only once its backend exists and never stalls a cycle. ``torch_threads``: torch's
    intra-op threads after each build that loaded torch (``core.threads.limit_torch_threads``; the
    pool's backends plan one problem at a time; None leaves torch's default).
    """

    def __init__(self, cfg: OcpConfig, initial: str, preload: Sequence[str] = (), background: bool = True,
                 factory: Callable[..., Any] = make_planner, torch_threads: Optional[int] = 1) -> None:
        self.cfg = cfg
        self._factory = factory
        self._torch_threads = torch_threads
        self._built: dict[str, Any] = {}
        self.failed: dict[str, str] = {}
        self._build_lock = threading.Lock()
        self._switch_lock = threading.Lock()
        self._pending: dict[str, threading.Thread] = {}
        self.ensure(initial)
        self._active: tuple[str, Any] = (initial, self._built[initial])
        self.switches = 0
        todo = [n for n in preload if n != initial]
        self._thread: Optional[threading.Thread] = None
        if todo and background:
            self._thread = threading.Thread(target=self._preload, args=(todo,), name="plannetx-preload", daemon=True)
            self._thread.start()
        else:
            self._preload(todo)

    def _preload(self, names: Sequence[str]) -> None:
        for name in names:
            try:
                self.ensure(name)
            except ValueError as exc:
                log.warning("could not preload planner %r: %s", name, exc)

    def wait_preloaded(self, timeout: Optional[float] = None) -> bool:
        """Block until the background preload finished (True) or timeout."""
        if self._thread is not None:
            self._thread.join(timeout)
            return not self._thread.is_alive()
        return True

    def built(self) -> tuple[str, ...]:
        return tuple(sorted(self._built))

    def ensure(self, name: str) -> Any:
        """The backend ``name``, building it if needed; ValueError with the reason if unknown or it fails."""
        if name in self._built:
            return self._built[name]
        valid = available_planners()
        if name not in valid:
            raise ValueError(f"unknown planner {name!r}; valid planners: {', '.join(valid)}")
        with self._build_lock:
            if name in self._built:
                return self._built[name]
            t0 = time.perf_counter()
            try:
                planner = self._factory(name, self.cfg)
            except Exception as exc:  # noqa: BLE001 - any backend failure is a reason to reject
                self.failed[name] = f"{type(exc).__name__}: {exc}"
                raise ValueError(f"planner {name!r} failed to load: {self.failed[name]}") from None
            if self._torch_threads is not None:
                limit_torch_threads(self._torch_threads)
            self._built[name] = planner
            self.failed.pop(name, None)
            log.info("built planner %r in %.2f s", name, time.perf_counter() - t0)
            return planner

    def ready(self, name: str) -> bool:
        """True if ``name`` is built; otherwise start building it in the background and return False.

        ValueError (with the reason) if ``name`` is unknown or its build failed. Never blocks, so a
        single-threaded node can validate a switch without stalling a planning cycle.
        """
        if name in self._built:
            return True
        valid = available_planners()
        if name not in valid:
            raise ValueError(f"unknown planner {name!r}; valid planners: {', '.join(valid)}")
        if name in self.failed:  # report the failure once; the next request builds it again
            raise ValueError(f"planner {name!r} failed to load: {self.failed.pop(name)}")
        with self._switch_lock:
            building = self._pending.get(name)
            if building is None or not building.is_alive():
                building = threading.Thread(target=self._preload, args=([name],), name=f"plannetx-build-{name}",
                                            daemon=True)
                self._pending[name] = building
                building.start()
        return False

    def active(self) -> tuple[str, Any]:
        """(name, planner) of the active backend: one consistent snapshot per planning cycle."""
        return self._active

    def switch(self, name: str) -> tuple[str, str]:
        """Make ``name`` (already built, see ``ensure``) active; resets its warm start. Returns (old, new)."""
        planner = self.ensure(name)
        with self._switch_lock:
            old = self._active[0]
            if old != name:
                planner.reset()
                self._active = (name, planner)
                self.switches += 1
        return old, name

    def reset_all(self) -> None:
        """Forget warm starts of every built backend (the scenario jumped)."""
        for p in list(self._built.values()):
            p.reset()


def braking_fallback(cfg: OcpConfig, x0: np.ndarray, planner: str, reason: str, fallback: bool = True) -> Plan:
    """The core braking plan with a status that says why it is used (success=False)."""
    t0 = time.perf_counter()
    states, controls = braking_plan(cfg, x0)
    return Plan(states, controls, PlanStatus(planner=planner, success=False, solver_status="braking",
                                             solve_time_s=time.perf_counter() - t0, fallback_used=fallback,
                                             message=reason))


@dataclasses.dataclass(frozen=True)
class InputDecision:
    """Which inputs a plan uses: the problem (or None -> braking plan with ``reason``) and the report."""

    problem: Optional[PlanningProblem]
    reason: str
    report: dict[str, Any]


class InputBuffer:
    """Latest lead prediction and speed limit with their stamps (ns); decides per ego stamp what to use."""

    def __init__(self, cfg: OcpConfig, runtime: PlannerRuntimeConfig) -> None:
        self.cfg = cfg
        self.runtime = runtime
        self.lead: Optional[np.ndarray] = None
        self.lead_stamp: Optional[int] = None
        self.limit: Optional[SpeedLimit] = None
        self.limit_received_s: Optional[float] = None  # monotonic wall time: Float64MultiArray has no stamp

    def set_lead(self, lead: Optional[np.ndarray], stamp_ns: int) -> None:
        self.lead, self.lead_stamp = lead, int(stamp_ns)

    def set_limit(self, limit: SpeedLimit, received_s: float) -> None:
        """The speed limit (no header: its age is the wall time since ``received_s``, monotonic s)."""
        self.limit, self.limit_received_s = limit, float(received_s)

    def ready_for(self, stamp_ns: int) -> bool:
        """True when a lead prediction with at least this stamp and some speed limit have arrived."""
        return (self.lead_stamp is not None and self.lead_stamp >= stamp_ns
                and self.limit_received_s is not None)

    def decide(self, x0: np.ndarray, stamp_ns: int, now_s: float) -> InputDecision:
        """Build the planning problem for the ego state x0 (4,) at ``stamp_ns`` (ns, message time) at
        monotonic wall time ``now_s`` (for the speed limit's age); may raise ValueError.

        Lead: age = ego stamp - lead stamp; 'missing' (never received) -> ``missing_lead_policy``;
        'none' (zero points) -> free road; 'stale' (age > max_input_age_s) -> ``stale_lead_policy``.
        Speed limit: 'missing' -> (v_max, v_max, inf) of the OcpConfig; 'stale' (not received for
        max_input_age_s of wall time) -> the last one is used and reported stale.
        """
        rt = self.runtime
        report: dict[str, Any] = {}
        reason = ""
        lead = self.lead
        if self.lead_stamp is None:
            report.update(lead_input="missing", lead_age_s=math.nan)
            lead = None
            if rt.missing_lead_policy == "brake":
                reason = "no lead prediction received (missing_lead_policy=brake): braking plan"
        else:
            age = (stamp_ns - self.lead_stamp) * 1e-9
            state = "ok" if lead is not None else "none"
            if age > rt.max_input_age_s:
                state = "stale"
                if rt.stale_lead_policy == "brake":
                    reason = (f"lead prediction stale ({age:.3f} s > max_input_age_s {rt.max_input_age_s:g}): "
                              "braking plan")
                elif rt.stale_lead_policy == "drop":
                    lead = None
            report.update(lead_input=state, lead_age_s=age)
        if self.limit_received_s is None:
            limit = SpeedLimit(self.cfg.v_max, self.cfg.v_max)
            report.update(speed_limit_input="missing", speed_limit_age_s=math.nan)
        else:
            age = now_s - self.limit_received_s
            assert self.limit is not None   # set together with limit_received_s
            limit = self.limit
            report.update(speed_limit_input="stale" if age > rt.max_input_age_s else "ok", speed_limit_age_s=age)
        problem = PlanningProblem(x0, lead, limit)
        problem.check_horizon(self.cfg.horizon)
        return InputDecision(None if reason else problem, reason, report)
