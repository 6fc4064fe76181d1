"""The planner interface every backend implements (MPC, learned models, fallback)."""
from __future__ import annotations

from typing import Protocol, runtime_checkable

from ..config import OcpConfig
from ..types import Plan, PlanningProblem


@runtime_checkable
class Planner(Protocol):
    """A longitudinal planner for one ``OcpConfig``.

    ``plan`` raises ``ValueError`` for invalid input and otherwise always returns a finite ``Plan``;
    a failure inside the backend yields a safe fallback plan with ``status.fallback_used``.
    ``reset`` forgets warm-start memory (call it when the scenario jumps).
    """

    name: str
    config: OcpConfig

    def plan(self, problem: PlanningProblem) -> Plan: ...

    def reset(self) -> None: ...
