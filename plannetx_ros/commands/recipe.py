"""`plannetx-ros recipe FILE`: run a whole training recipe (datasets, DAgger rounds, export) in order.

The file format and what "done", "resume", "todo" and "mismatch" mean are in
``core/learning/recipe.py``. Every step is checked before the first one runs: a step whose output
exists with the step's options and is complete is skipped, a partial one is resumed, and any output
made with other options stops the recipe with one line naming it (nothing is deleted; an export over
a different file needs ``--overwrite``). The dataset and aggregate steps are the commands of the same
names with the options written in the recipe (their defaults otherwise), the train steps are
`plannetx-ros train` on the round's TrainConfig, the compress steps `plannetx-ros compress`, the average
steps ``core.learning.average.average_checkpoints``.
"""
from __future__ import annotations

import argparse
import dataclasses
import importlib
import time
from typing import Any


def register(p: argparse.ArgumentParser) -> None:
    p.add_argument("recipe", help="recipe YAML, e.g. configs/train/plannetx.yaml")
    p.add_argument("--dry-run", action="store_true", help="print the steps and their state; run nothing")
    p.add_argument("--overwrite", action="store_true",
                   help="let the export step replace an existing, different checkpoint")
    p.add_argument("--no-export", action="store_true",
                   help="leave the export step out (train, then check the model before shipping it)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar inside a training epoch")
    p.set_defaults(func=run)


def _command_args(command: str, options: dict, where: str) -> argparse.Namespace:
    """The parsed options of `plannetx-ros COMMAND` for a recipe step's mapping (``n_per_kind: 60`` is
    ``--n-per-kind 60``, ``overspeed: true`` the flag): the command's own parser and defaults."""
    module = importlib.import_module(f"plannetx_ros.commands.{command}")
    parser = argparse.ArgumentParser(prog=f"plannetx-ros {command}", add_help=False)
    module.register(parser)
    flags = {a.dest: a for a in parser._actions if a.option_strings}
    argv: list[str] = []
    for key, val in options.items():
        action = flags.get(str(key).replace("-", "_"))
        if action is None:
            raise ValueError(f"{where}: unknown {command} option {key!r}; valid options: {sorted(flags)}")
        flag = action.option_strings[-1]
        if action.nargs == 0:   # a store_true flag
            if not isinstance(val, bool):
                raise ValueError(f"{where}: {key} must be true or false, got {val!r}")
            if val:
                argv.append(flag)
        elif val is not None:
            argv += [flag, ",".join(map(str, val)) if isinstance(val, list) else str(val)]
    try:
        return parser.parse_args(argv)
    except SystemExit:
        raise ValueError(f"{where}: invalid {command} options {options!r} (see `plannetx-ros {command} --help`)") \
            from None


def _command_line(command: str, options: dict) -> str:
    parts = [f"plannetx-ros {command}"]
    for key, val in options.items():
        flag = "--" + str(key).replace("_", "-")
        if val is True:
            parts.append(flag)
        elif val is not False and val is not None:
            parts.append(f"{flag} {','.join(map(str, val)) if isinstance(val, list) else val}")
    return " ".join(parts)


def _plan(recipe: Any, overwrite: bool) -> list[tuple[Any, Any, str, Any]]:
    """(step, status, command line, what to run) for each step, in order."""
    from pathlib import Path

    from ..core.config import OcpConfig
    from ..core.learning import recipe as rc
    from ..core.learning.train import TrainConfig
    from . import aggregate as agg_cmd
    from . import dataset as ds_cmd

    cfg = OcpConfig()
    plan = []
    for i, step in enumerate(recipe.steps):
        where = f"{recipe.path}: step {i + 1} ({step.kind} {step.out})"
        if step.kind == "dataset":
            args = _command_args("dataset", step.options, where)
            if args.ocp:
                raise ValueError(f"{where}: the recipe's datasets use the built-in OcpConfig (no 'ocp' option)")
            splits = ds_cmd.split_configs(args)
            parts = [rc.dataset_status(Path(args.out) / split, cfg, dcfg) for split, dcfg in splits]
            states = {p.state for p in parts}
            # only the splits that are not complete are (re)run
            todo = ",".join(split for (split, _), part in zip(splits, parts) if part.state != "done")
            args = argparse.Namespace(**{**vars(args), "splits": todo})
            state = next(s for s in ("mismatch", "resume", "todo", "done") if s in states)
            if state == "todo" and "done" in states:
                state = "resume"
            status = rc.Status(state, "; ".join(p.why for p in parts))
            plan.append((step, status, _command_line("dataset", step.options), ("dataset", args)))
        elif step.kind == "aggregate":
            args = _command_args("aggregate", step.options, where)
            status = rc.aggregate_status(args.out, cfg, agg_cmd.config_of(args), args.policy, args.checkpoint)
            plan.append((step, status, _command_line("aggregate", step.options), ("aggregate", args)))
        elif step.kind == "train":
            tcfg = TrainConfig(**step.options)
            status = rc.train_status(tcfg)
            init = f" from {tcfg.init_from}" if tcfg.init_from else ""
            line = (f"plannetx-ros train ({step.round}: {tcfg.model}{init}, {tcfg.epochs} epoch(s)"
                    f"{f', stop after {tcfg.stop_after}' if tcfg.stop_after else ''} on {tcfg.train_data})")
            plan.append((step, status, line, ("train", tcfg)))
        elif step.kind == "compress":
            o = step.options
            status = rc.compress_status(rc.compress_recipe_of(step), o["checkpoint"], step.out)
            line = f"plannetx-ros compress {o['recipe']} {o['checkpoint']} {step.out} ({step.round}: {o['method']})"
            plan.append((step, status, line, ("compress", argparse.Namespace(
                recipe=o["recipe"], checkpoint=o["checkpoint"], out=step.out, overwrite=False))))
        elif step.kind == "average":
            o = step.options
            status = rc.average_status(step)
            pairs = ", ".join(f"{c} x {w:.3g}" for c, w in zip(o["checkpoints"], o["weights"]))
            plan.append((step, status, f"average {pairs} -> {step.out} ({step.round})", ("average", step)))
        else:
            status = rc.export_status(step.options["from"], step.out)
            if status.state == "mismatch" and overwrite:
                status = rc.Status("todo", f"{step.out}: will be replaced (--overwrite)")
            plan.append((step, status, f"copy {step.options['from']} (+ .json) -> {step.out}", ("export", step)))
    return plan


def _export(src: str, dst: str) -> None:
    import os
    import shutil
    from pathlib import Path

    s, d = Path(src), Path(dst)
    missing = [str(q) for q in (s, s.with_suffix(".json")) if not q.is_file()]
    if missing:   # checked before anything is copied, so that the pair is never half replaced
        raise ValueError(f"cannot export {s}: {', '.join(missing)} missing")
    d.parent.mkdir(parents=True, exist_ok=True)
    for a, b in ((s.with_suffix(".json"), d.with_suffix(".json")), (s, d)):
        tmp = b.with_name(b.name + ".tmp")
        shutil.copyfile(a, tmp)
        os.replace(tmp, b)
    print(f"exported {d}", flush=True)


def run(args: argparse.Namespace) -> int:
    from ..core.learning.recipe import Recipe
    from . import aggregate as agg_cmd
    from . import compress as compress_cmd
    from . import dataset as ds_cmd
    from .train import run_training

    recipe = Recipe.from_yaml(args.recipe)
    if args.no_export:
        recipe = dataclasses.replace(recipe, steps=tuple(st for st in recipe.steps if st.kind != "export"))
    plan = _plan(recipe, args.overwrite)
    width = len(str(len(plan)))
    for i, (_step, status, line, _) in enumerate(plan):
        print(f"[{i + 1:{width}d}/{len(plan)}] {status.state:8s} {line}", flush=True)
        print(f"{'':{2 * width + 12}s}{status.why}", flush=True)
    bad = [(i, s) for i, (_, s, _, _) in enumerate(plan) if s.state == "mismatch"]
    if bad:
        i, status = bad[0]
        raise ValueError(f"step {i + 1} refused: {status.why}"
                         + (f" ({len(bad) - 1} more step(s) refused)" if len(bad) > 1 else ""))
    if args.dry_run:
        return 0
    t_all = time.perf_counter()
    for i, (_step, status, line, (kind, what)) in enumerate(plan):
        if kind in ("export", "average"):
            # their state compares bytes an earlier step of this invocation may have just made (the run an
            # export copies, the sources an average records), so the state at planning time says nothing now
            from ..core.learning import recipe as rc

            status = rc.export_status(what.options["from"], what.out) if kind == "export" else rc.average_status(what)
            if status.state == "mismatch" and (kind == "average" or not args.overwrite):
                raise ValueError(f"step {i + 1} refused: {status.why}")
        if status.state == "done":
            continue
        print(f"== step {i + 1}/{len(plan)}: {line}", flush=True)
        t0 = time.perf_counter()
        if kind == "dataset":
            ds_cmd.run(what)
        elif kind == "aggregate":
            agg_cmd.run(what)
        elif kind == "train":
            run_training(what, progress=not args.no_progress)
        elif kind == "compress":
            compress_cmd.run(what)
        elif kind == "average":
            from ..core.learning.average import average_checkpoints

            average_checkpoints(what.options["checkpoints"], what.options["weights"], what.out,
                                what.options.get("test_data", ""))
            print(f"averaged {what.out}", flush=True)
        else:
            _export(what.options["from"], what.out)
        print(f"== step {i + 1}/{len(plan)} done in {time.perf_counter() - t0:.0f} s", flush=True)
    print(f"recipe {recipe.path}: all {len(plan)} steps done ({time.perf_counter() - t_all:.0f} s this run)")
    return 0

