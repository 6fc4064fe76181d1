"""Planner backends and their registry."""
from .base import Planner
from .registry import available_planners, describe_planners, make_planner, register_planner

__all__ = ["Planner", "available_planners", "describe_planners", "make_planner", "register_planner"]
