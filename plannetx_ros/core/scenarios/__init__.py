"""Closed-loop scenarios: the paper's synthetic kinds (braking lead, speed-limit change up/down, cut-in), the
benchmark's harder kinds and the benchmark suite (:func:`synthetic_suite`).

ROS-free. ``make_scenario(kind, seed)`` is deterministic; ``Scenario.name`` is ``"<kind>_<seed>"``.
Traffic cars are driven by the intelligent driver model (:mod:`.idm`). CommonRoad XML files (recorded,
non-reactive traffic): :func:`load_commonroad` (:mod:`.commonroad`; :func:`recorded_vehicles` lists
the recorded vehicles that can replace the ego).
"""
from .commonroad import load_commonroad, recorded_vehicles
from .idm import IdmParams, idm_acceleration
from .scenario import LANES, RecordedTrack, Scenario, TrafficCar
from .synthetic import (
                        ALL_KINDS,
                        EXTRA_KINDS,
                        SCENARIO_KINDS,
                        SUITE_SHARES,
                        TRAINING_KINDS,
                        builtin_suite,
                        make_scenario,
                        parse_scenario,
                        suite_counts,
                        synthetic_suite,
)

__all__ = ["LANES", "RecordedTrack", "IdmParams", "idm_acceleration", "SCENARIO_KINDS", "ALL_KINDS", "EXTRA_KINDS",
           "SUITE_SHARES", "TRAINING_KINDS", "Scenario", "TrafficCar", "builtin_suite", "make_scenario",
           "parse_scenario", "suite_counts", "synthetic_suite", "load_commonroad", "recorded_vehicles"]
