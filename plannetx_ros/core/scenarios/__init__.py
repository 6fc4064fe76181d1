"""Synthetic closed-loop scenarios (paper section 4): braking lead, speed-limit change up/down, cut-in.

ROS-free. ``make_scenario(kind, seed)`` is deterministic; ``Scenario.name`` is ``"<kind>_<seed>"``.
Traffic cars are driven by the intelligent driver model (:mod:`.idm`). CommonRoad XML files (recorded,
non-reactive traffic): :func:`load_commonroad` (:mod:`.commonroad`).
"""
from .commonroad import load_commonroad
from .idm import IdmParams, idm_acceleration
from .scenario import LANES, RecordedTrack, Scenario, TrafficCar
from .synthetic import SCENARIO_KINDS, builtin_suite, make_scenario, parse_scenario

__all__ = ["LANES", "RecordedTrack", "IdmParams", "idm_acceleration", "SCENARIO_KINDS", "Scenario", "TrafficCar", "builtin_suite",
           "make_scenario", "parse_scenario", "load_commonroad"]
