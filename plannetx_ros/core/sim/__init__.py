"""ROS-free closed-loop simulator: scenario traffic (IDM) + ego under the exact quadruple integrator."""
from .runtime import BackendPool, InputBuffer, PlannerRuntimeConfig, braking_fallback
from .closed_loop import ClosedLoopSim, Observation, SimEvent, SimResult, run_closed_loop, safety_distance

__all__ = ["BackendPool", "InputBuffer", "PlannerRuntimeConfig", "braking_fallback", "ClosedLoopSim", "Observation", "SimEvent", "SimResult", "run_closed_loop", "safety_distance"]
