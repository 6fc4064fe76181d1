"""Offline reading of recorded bags with an independent reader (``rosbags``), never the logger's memory."""
from .bag import BagInfo, RunSummary, bag_info, compare_runs, read_messages, run_summary

__all__ = ["BagInfo", "RunSummary", "bag_info", "compare_runs", "read_messages", "run_summary"]
