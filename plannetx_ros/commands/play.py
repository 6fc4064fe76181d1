"""`plannetx-ros play BAG`: publish a bag's recorded topics into the graph with their recorded timing
and QoS (the ``bag_player`` node in this process): what ``ros2 bag play`` does, for installs
without the ROS CLI. By default the scenario inputs and /clock are played, so a live planner answers."""
from __future__ import annotations

import argparse
import os
from pathlib import Path


def register(p: argparse.ArgumentParser) -> None:
    p.add_argument("bag", type=Path, help="bag folder (metadata.yaml + .mcap) or a .mcap file")
    p.add_argument("--rate", type=float, default=1.0, help="playback speed factor (default 1)")
    p.add_argument("--start-offset", type=float, default=0.0, help="skip the bag's first seconds")
    p.add_argument("--loop", action="store_true", help="play again from the start at the end (Ctrl-C stops)")
    p.add_argument("--topics", default="", help="comma-separated fully qualified topics to play, '*' = all "
                                                "(default: the scenario inputs and /clock)")
    p.add_argument("--clock-hz", type=float, default=0.0, help="publish the playback time on /clock at this rate")
    p.add_argument("--wait-for-subscribers", type=int, default=0,
                   help="start once every played topic has this many subscriptions")
    p.add_argument("--domain-id", type=int, default=int(os.environ.get("ROS_DOMAIN_ID", "0")),
                   help="ROS domain to publish into ($ROS_DOMAIN_ID or 0)")
    p.set_defaults(func=run)


def _ros_args(args: argparse.Namespace) -> list[str]:
    out = ["--ros-args", "-p", f"bag:={args.bag}", "-p", f"rate:={float(args.rate)}",
           "-p", f"start_offset_s:={float(args.start_offset)}", "-p", f"loop:={'true' if args.loop else 'false'}",
           "-p", f"clock_hz:={float(args.clock_hz)}", "-p", f"wait_for_subscribers:={int(args.wait_for_subscribers)}"]
    topics = [t.strip() for t in args.topics.split(",") if t.strip()]
    if topics:
        out += ["-p", "topics:=[" + ",".join(f"'{t}'" for t in topics) + "]"]
    return out


def run(args: argparse.Namespace) -> int:
    from ..offline.bagfile import check_bag

    check_bag(args.bag)  # one clear line before ROS starts
    if not 0 <= args.domain_id <= 101:
        raise ValueError(f"--domain-id must be in [0, 101], got {args.domain_id}")
    os.environ["ROS_DOMAIN_ID"] = str(args.domain_id)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    from ..nodes.bag_player import main

    return main(_ros_args(args))
