"""The intelligent driver model (Treiber, Hennecke, Helbing 2000) used to drive traffic cars."""
from __future__ import annotations

import dataclasses
import math
from typing import Optional


@dataclasses.dataclass(frozen=True)
class IdmParams:
    """IDM parameters: desired speed ``v_des`` [m/s], max accel ``a_max`` [m/s^2], comfortable
    deceleration ``b_comf`` [m/s^2], time headway ``t_headway`` [s], jam distance ``s0`` [m],
    exponent ``delta``, and a physical braking bound ``b_max`` [m/s^2] the output is clipped to."""

    v_des: float = 25.0
    a_max: float = 1.5
    b_comf: float = 2.0
    t_headway: float = 1.5
    s0: float = 2.0
    delta: float = 4.0
    b_max: float = 8.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"IdmParams.{f.name} must be a finite number, got {value!r}")
            object.__setattr__(self, f.name, float(value))
        if self.v_des < 0:
            raise ValueError(f"IdmParams.v_des must be >= 0, got {self.v_des}")
        for name in ("a_max", "b_comf", "delta", "b_max"):
            if getattr(self, name) <= 0:
                raise ValueError(f"IdmParams.{name} must be > 0, got {getattr(self, name)}")
        for name in ("t_headway", "s0"):
            if getattr(self, name) < 0:
                raise ValueError(f"IdmParams.{name} must be >= 0, got {getattr(self, name)}")


def idm_acceleration(p: IdmParams, v: float, v_des: float, gap: Optional[float] = None,
                     v_leader: float = 0.0) -> float:
    """IDM acceleration [m/s^2] at speed v towards ``v_des`` (overrides p.v_des, e.g. a speed limit),
    behind a leader at bumper gap ``gap`` [m] driving ``v_leader`` (None = free road). Clipped to
    [-b_max, a_max]. ``v_des <= 0`` means "stop": brake at ``b_max`` while moving, stay at rest
    (the IDM's free-road term has no standstill for v_des -> 0, the car would creep)."""
    if v_des <= 0.0:
        free = -math.inf if v > 0.0 else 0.0
    else:
        free = 1.0 - (max(v, 0.0) / max(v_des, 0.1)) ** p.delta
    inter = 0.0
    if gap is not None:
        s_star = p.s0 + max(0.0, v * p.t_headway + v * (v - v_leader) / (2.0 * math.sqrt(p.a_max * p.b_comf)))
        inter = (s_star / max(gap, 0.1)) ** 2
    return float(min(max(p.a_max * (free - inter), -p.b_max), p.a_max))
