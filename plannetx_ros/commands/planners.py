"""`plannetx-ros planners`: list the registered backends."""
from __future__ import annotations

import argparse


def register(p: argparse.ArgumentParser) -> None:
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..core.planners import describe_planners

    for name, desc in describe_planners().items():
        print(f"{name:14s} {desc}")
    return 0
