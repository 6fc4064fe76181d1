"""Closed-loop evaluation (ROS-free): the metrics (one definition), the tables and the plots."""
from .metrics import (
                      AGGREGATION,
                      COLLISION_CLASSES,
                      RUN_KEYS,
                      RunTrace,
                      aggregate,
                      aggregate_rows,
                      run_metrics,
                      timing_stats,
                      trajectory_distance,
)

__all__ = ["AGGREGATION", "COLLISION_CLASSES", "RUN_KEYS", "RunTrace", "aggregate", "aggregate_rows", "run_metrics",
           "timing_stats", "trajectory_distance"]
