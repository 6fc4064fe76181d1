"""`plannetx-ros bag-info PATH`: topics, types, counts, duration, planner switches and provenance (read
with rosbags); a path that is not a readable bag gets one line saying what is wrong."""
from __future__ import annotations

import argparse
import json
from pathlib import Path


def register(p: argparse.ArgumentParser) -> None:
    p.add_argument("path", type=Path, help="bag folder (metadata.yaml + .mcap) or a bare .mcap file")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..offline import bag_info

    info = bag_info(args.path)
    if args.json:
        print(json.dumps({"path": info.path, "duration_s": info.duration_s, "messages": info.total,
                          "topics": {t: {"type": ty, "count": c} for t, (ty, c) in info.topics.items()},
                          "switches": [{"stamp_ns": s, "switch": w} for s, w in info.switches],
                          "backends": {b: info.backends.count(b) for b in dict.fromkeys(info.backends)},
                          "custom_data": info.custom}, indent=2))
    else:
        print(info.format())
    return 0
