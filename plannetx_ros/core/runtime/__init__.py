"""ROS-free runtimes of the nodes: the planner node's backend pool and input buffer (:mod:`.planner`)
and the scenario player's configuration and per-step control (:mod:`.player`). The nodes only wire
these to topics and parameters; the simulation itself is :mod:`plannetx_ros.core.sim`."""
from .planner import (
                      MISSING_LEAD_POLICIES,
                      STALE_LEAD_POLICIES,
                      BackendPool,
                      InputBuffer,
                      InputDecision,
                      PlannerRuntimeConfig,
                      braking_fallback,
)
from .player import PLAYER_MODES, PlayerConfig, braking_control, control_at

__all__ = ["MISSING_LEAD_POLICIES", "STALE_LEAD_POLICIES", "BackendPool", "InputBuffer", "InputDecision",
           "PlannerRuntimeConfig", "braking_fallback", "PLAYER_MODES", "PlayerConfig", "braking_control", "control_at"]
