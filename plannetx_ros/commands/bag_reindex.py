"""`plannetx-ros bag-reindex BAG`: what `ros2 bag reindex` does, plus recovery after a crash.

Reads every MCAP file of the bag folder from the start; a truncated or damaged one (a logger killed
with SIGKILL) is rewritten with all its complete chunks, the original kept as ``<file>.damaged``;
``metadata.yaml`` is rebuilt from the files (an existing one is kept as ``metadata.yaml.orig``).
Nothing is deleted.
"""
from __future__ import annotations

import argparse
from pathlib import Path


def register(p: argparse.ArgumentParser) -> None:
    p.add_argument("path", type=Path, help="bag folder holding the .mcap file(s)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..offline import bag_info, reindex

    report = reindex(args.path)
    print(report.format())
    info = bag_info(args.path)  # read back with rosbags: the bag is readable again
    print(f"readable: {info.total} messages on {len(info.topics)} topic(s), {info.duration_s:.3f} s")
    return 0
