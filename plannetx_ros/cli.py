"""The ``plannetx-ros`` command. Each subcommand lives in ``plannetx_ros/commands/<name>.py`` and
provides ``register(subparsers)``; the modules are imported lazily so ``--help`` stays fast."""
from __future__ import annotations

import argparse
import importlib
import logging
import sys
from typing import Optional, Sequence

# subcommand name -> (module, one-line help). Modules are imported only when their command runs.
COMMANDS: dict[str, tuple[str, str]] = {
    "demo": ("plannetx_ros.commands.demo", "closed-loop demo on built-in scenarios, with a summary"),
    "bench": ("plannetx_ros.commands.bench", "planning-time benchmarks (paper method): `bench mpc`"),
    "plan": ("plannetx_ros.commands.plan", "solve one planning problem given on the command line and print the plan"),
    "planners": ("plannetx_ros.commands.planners", "list the registered planner backends"),
    "dataset": ("plannetx_ros.commands.dataset", "generate the expert dataset (sharded, resumable) with the mpc backend"),
    "train": ("plannetx_ros.commands.train", "train a learned planner (plannetx, plannetx_enc, bc, plannetx_lu) from YAML"),
    "evaluate": ("plannetx_ros.commands.evaluate", "open-loop metrics on the test set (the paper's Table 1)"),
    "bench-planners": ("plannetx_ros.commands.bench_planners", "planning/policy time of all planners (paper method)"),
    "launch": ("plannetx_ros.commands.launch", "start scenario_player, planner and mcap_logger as processes (one domain)"),
    "swap": ("plannetx_ros.commands.swap", "switch the running planner node's backend: `swap NAME`"),
    "bag-info": ("plannetx_ros.commands.bag_info", "topics, counts, duration and planner switches of a bag"),
    "demo-nodes": ("plannetx_ros.commands.demo_nodes", "three-node closed loop with a runtime swap, bags and a summary"),
    "bench-ros": ("plannetx_ros.commands.bench_ros", "ROS benchmarks: `bench-ros latency`, `bench-ros logger`"),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="plannetx-ros",
        description="PlanNetX longitudinal planning for ROS 2: globally optimal MPC, learned planners, "
                    "nodes, bags and benchmarks.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Run `plannetx-ros <command> --help` for the options of a command.")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", metavar="<command>")
    for name, (_, help_text) in COMMANDS.items():
        sub.add_parser(name, help=help_text, add_help=False)
    return parser


def main(argv: Optional[Sequence[str]] = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    # Parse only up to the command name; the command's own parser takes the rest.
    top, rest = parser.parse_known_args(argv)
    logging.basicConfig(level=logging.DEBUG if top.verbose else logging.INFO,
                        format="%(levelname)s %(name)s: %(message)s")
    if top.command is None:
        parser.print_help()
        return 0
    if top.command == "bench" and rest[:1] == ["planners"] and "bench-planners" in COMMANDS:
        top.command, rest = "bench-planners", rest[1:]  # `bench planners` is `bench-planners`
    module_name, help_text = COMMANDS[top.command]
    module = importlib.import_module(module_name)
    sub = argparse.ArgumentParser(prog=f"plannetx-ros {top.command}", description=help_text)
    module.register(sub)
    args = sub.parse_args(rest)
    try:
        return int(args.func(args) or 0)
    except ValueError as exc:  # invalid user input: a clear message, no traceback
        print(f"plannetx-ros {top.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # output piped into `head` and the like
        sys.stderr.close()
        return 0


if __name__ == "__main__":
    sys.exit(main())
