"""Offline work on recorded bags, without a running ROS graph: reading (with an independent reader,
``rosbags`` / ``mcap``, never the logger's memory), writing the rosbag2 layout, reindexing, replaying
through any backend, and comparing runs (report, JSON, plots)."""
from .bag import (
                  BagInfo,
                  BagRun,
                  RunSummary,
                  bag_info,
                  compare_runs,
                  custom_data,
                  load_run,
                  read_messages,
                  read_raw,
                  run_summary,
)
from .bagfile import BagWriter, check_bag, reindex, validate_mcap

__all__ = ["BagInfo", "BagRun", "BagWriter", "RunSummary", "bag_info", "check_bag", "compare_runs", "custom_data",
           "load_run", "read_messages", "read_raw", "reindex", "run_summary", "validate_mcap"]
