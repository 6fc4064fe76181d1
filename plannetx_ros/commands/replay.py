"""`plannetx-ros replay BAG --planner NAME --out BAG2`: the recorded inputs of BAG (ego state, lead
prediction, speed limit at each step) re-planned offline, without ROS, by any registered backend,
written as a bag of the same layout (inputs copied, new plans, controls and statuses); deterministic."""
from __future__ import annotations

import argparse
from pathlib import Path


def register(p: argparse.ArgumentParser) -> None:
    p.add_argument("bag", type=Path, help="recorded bag folder (or .mcap file)")
    p.add_argument("--planner", required=True, help="backend name (see `plannetx-ros planners`)")
    p.add_argument("--out", type=Path, required=True, help="bag folder to write (must not exist)")
    p.add_argument("--ocp", type=Path, default=None, help="OcpConfig YAML (default: params/ocp.yaml defaults)")
    p.add_argument("--overwrite", action="store_true", help="replace --out if plannetx_ros wrote it")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..core.config import OcpConfig
    from ..offline.replay import replay

    cfg = OcpConfig.from_yaml(args.ocp) if args.ocp else OcpConfig()
    result = replay(args.bag, args.planner, args.out, cfg, overwrite=args.overwrite)
    print(result.format())
    return 0
