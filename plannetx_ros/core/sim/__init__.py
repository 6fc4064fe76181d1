"""ROS-free closed-loop simulator: scenario traffic (IDM) + ego under the exact quadruple integrator."""
from .closed_loop import ClosedLoopSim, Observation, SimConfig, SimEvent, SimResult, run_closed_loop, safety_distance

__all__ = ["ClosedLoopSim", "Observation", "SimConfig", "SimEvent", "SimResult", "run_closed_loop", "safety_distance"]
