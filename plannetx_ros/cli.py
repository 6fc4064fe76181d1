"""The ``plannetx-ros`` command. Each subcommand lives in ``plannetx_ros/commands/<name>.py`` and
provides ``register(parser)``; the modules are imported lazily so ``--help`` stays fast.

``--help`` lists the user commands, then the benchmark harness (``BENCH_COMMANDS``: ``bench
mpc|planners|ros|logger|scan|branching`` and ``benchmark``); the old spellings in ``ALIASES`` still
work and are not listed.
"""
from __future__ import annotations

import argparse
import importlib
import logging
import sys
from typing import Optional, Sequence

# subcommand name -> (module, one-line help). Modules are imported only when their command runs.
COMMANDS: dict[str, tuple[str, str]] = {
    "demo": ("plannetx_ros.commands.demo", "the three nodes in closed loop on built-in scenarios with a runtime swap, "
                                           "bags and a summary (`--plain`: the same scenarios in plain Python)"),
    "bench": ("plannetx_ros.commands.bench", "timing benchmarks (paper method): `bench mpc|planners|ros|logger|scan|"
                                             "branching`"),
    "plan": ("plannetx_ros.commands.plan", "solve one planning problem given on the command line and print the plan"),
    "planners": ("plannetx_ros.commands.planners", "list the registered planner backends"),
    "dataset": ("plannetx_ros.commands.dataset",
                "generate the expert dataset (sharded, resumable) with the mpc backend"),
    "aggregate": ("plannetx_ros.commands.aggregate",
                  "closed-loop data aggregation (DAgger): MPC labels on the states a policy visits"),
    "train": ("plannetx_ros.commands.train",
              "train a learned planner (plannetx, plannetx_enc, bc, plannetx_lu) from YAML"),
    "recipe": ("plannetx_ros.commands.recipe",
               "run a whole training recipe (datasets, DAgger rounds, export) in order, resumably"),
    "evaluate": ("plannetx_ros.commands.evaluate", "open-loop metrics on the test set (the paper's Table 1)"),
    "bench-planners": ("plannetx_ros.commands.bench_planners", "planning/policy time of all planners (paper method)"),
    "launch": ("plannetx_ros.commands.launch",
               "start scenario_player, planner and mcap_logger as processes (one domain)"),
    "swap": ("plannetx_ros.commands.swap", "switch the running planner node's backend: `swap NAME`"),
    "bag-info": ("plannetx_ros.commands.bag_info", "topics, counts, duration and planner switches of a bag"),
    "bag-reindex": ("plannetx_ros.commands.bag_reindex",
                    "rebuild metadata.yaml and a readable file of a bag (after a crash)"),
    "play": ("plannetx_ros.commands.play", "publish a bag's recorded topics into the graph (like `ros2 bag play`)"),
    "replay": ("plannetx_ros.commands.replay",
               "re-plan a bag's recorded inputs offline through any backend into a new bag"),
    "compare": ("plannetx_ros.commands.compare",
                "compare bags: plan differences, driven metrics, timing; report.md, JSON, plots"),
    "demo-nodes": ("plannetx_ros.commands.demo_nodes",
                   "three-node closed loop with a runtime swap, bags and a summary"),
    "bench-ros": ("plannetx_ros.commands.bench_ros", "ROS benchmarks: `bench-ros latency`, `bench-ros logger`"),
    "benchmark": ("plannetx_ros.commands.benchmark",
                  "closed-loop benchmark of planners vs the MPC (the paper's Table 2), parallel or on Ray"),
    "compress": ("plannetx_ros.commands.compress",
                 "compressed PlanNetX from a recipe (l1-structured pruning, int8, fp16)"),
    "export-onnx": ("plannetx_ros.commands.export_onnx",
                    "export a checkpoint's roll-out or policy to ONNX: `export-onnx CHECKPOINT OUT`"),
}


# The benchmark harness: listed apart from the user commands.
BENCH_COMMANDS: tuple[str, ...] = ("bench", "benchmark")

# Old spellings, kept working (not listed): alias -> the command it stands for.
ALIASES: dict[str, str] = {"bench-planners": "bench planners", "bench-ros": "bench ros | bench logger",
                           "demo-nodes": "demo"}


class _DefaultsFormatter(argparse.HelpFormatter):
    """Appends ``(default: X)`` to an option's help unless the help already names its default."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if (action.option_strings and action.default not in (None, False, "", argparse.SUPPRESS)
                and "default" not in text.lower()):
            text += " (default: %(default)s)"
        return text


def _set_formatter(parser: argparse.ArgumentParser) -> None:
    """``_DefaultsFormatter`` for ``parser`` and all its nested subcommand parsers."""
    parser.formatter_class = _DefaultsFormatter
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for child in action.choices.values():
                _set_formatter(child)


def build_parser() -> argparse.ArgumentParser:
    bench = [n for n in BENCH_COMMANDS if n in COMMANDS]
    width = max(len(n) for n in COMMANDS) + 2
    epilog = "benchmark harness:\n" + "".join(f"  {n:{width}s}{COMMANDS[n][1]}\n" for n in bench)
    epilog += "\nRun `plannetx-ros <command> --help` for the options of a command."
    parser = argparse.ArgumentParser(
        prog="plannetx-ros",
        description="PlanNetX longitudinal planning for ROS 2: globally optimal MPC, learned planners, "
                    "nodes, bags and benchmarks.",
        formatter_class=argparse.RawDescriptionHelpFormatter, epilog=epilog)
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", metavar="<command>", title="commands")
    for name, (_, help_text) in COMMANDS.items():
        sub.add_parser(name, help=help_text, add_help=False)
    # the benchmark harness (in the epilog) and the aliases are parsed but not listed under "commands"
    sub._choices_actions = [a for a in sub._choices_actions if a.dest not in BENCH_COMMANDS and a.dest not in ALIASES]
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
    from .core.threads import limit_blas_threads

    limit_blas_threads(1)
    module_name, help_text = COMMANDS[top.command]
    module = importlib.import_module(module_name)
    sub = argparse.ArgumentParser(prog=f"plannetx-ros {top.command}", description=help_text)
    module.register(sub)
    _set_formatter(sub)
    args = sub.parse_args(rest)
    try:
        return int(args.func(args) or 0)
    except ValueError as exc:  # invalid user input: a clear message, no traceback
        print(f"plannetx-ros {top.command}: error: {exc}", file=sys.stderr)
        return 2
    except (FileNotFoundError, IsADirectoryError, NotADirectoryError, PermissionError) as exc:  # a user's path
        what = exc.strerror or type(exc).__name__
        print(f"plannetx-ros {top.command}: error: {what}: {exc.filename}" if exc.filename else
              f"plannetx-ros {top.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # output piped into `head` and the like
        sys.stderr.close()
        return 0


if __name__ == "__main__":
    sys.exit(main())
