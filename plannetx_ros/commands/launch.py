"""`plannetx-ros launch`: the three nodes as separate processes (like ``ros2 launch``, which PyPI lacks).

One ROS domain, discovery restricted to localhost, the params files of ``params/``; SIGINT/SIGTERM
are forwarded to the nodes, which are then stopped cleanly (SIGINT, then SIGTERM, then SIGKILL).
By default it returns when the scenario ends (the player exits) and the bag is closed.
"""
from __future__ import annotations

import argparse
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import IO, Any, Mapping, Optional, Sequence

import yaml

from msg_adapters.topics import NODES, fq


def params_dir() -> Path:
    """The params folder: $PLANNETX_PARAMS_DIR, the source checkout, the package's share folder found
    through the ament index (a colcon install: ``<install>/share/plannetx_ros/params``), or
    ``<python prefix>/share/plannetx_ros/params`` (pip). ValueError naming the places tried when none
    holds ``ocp.yaml`` (the nodes would otherwise start silently without their parameters)."""
    env = os.environ.get("PLANNETX_PARAMS_DIR")
    if env:
        if not (Path(env) / "ocp.yaml").exists():
            raise ValueError(f"PLANNETX_PARAMS_DIR={env} holds no ocp.yaml")
        return Path(env)
    tried = [Path(__file__).resolve().parents[2] / "params"]
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

        try:
            tried.append(Path(get_package_share_directory("plannetx_ros", print_warning=False)) / "params")
        except (PackageNotFoundError, OSError, ValueError):
            pass
    except ImportError:
        pass
    tried.append(Path(sys.prefix) / "share" / "plannetx_ros" / "params")
    for d in tried:
        if (d / "ocp.yaml").exists():
            return d
    raise ValueError("no params folder with ocp.yaml found (tried " + ", ".join(str(d) for d in tried)
                     + "); set PLANNETX_PARAMS_DIR or source the colcon install's setup script")


def ros_env(domain_id: int, base: Optional[Mapping[str, str]] = None) -> dict[str, str]:
    """The environment for node processes: inherited (keeps the wheels' LD_LIBRARY_PATH), own domain, localhost."""
    if not 0 <= int(domain_id) <= 101:
        raise ValueError(f"domain id must be in [0, 101], got {domain_id}")
    env = dict(os.environ if base is None else base)
    env["ROS_DOMAIN_ID"] = str(int(domain_id))
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ROS_LOCALHOST_ONLY", None)
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env


def node_command(name: str, overrides: Optional[Mapping[str, Any]] = None, params: Optional[Path] = None,
                 override_file: Optional[Path] = None) -> list[str]:
    """The command line that starts node ``name`` with its params files, then ``overrides``.

    Overrides are written to ``override_file`` (a params file keyed by the node's full name, passed
    last): a node-specific params-file entry wins over a plain ``-p`` (which applies to ``/**``).
    """
    if name not in NODES:
        raise ValueError(f"unknown node {name!r}; valid nodes: {', '.join(NODES)}")
    exe = Path(sys.executable).parent / name
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", f"plannetx_ros.nodes.{name}"]
    pdir = params if params is not None else params_dir()
    cmd.append("--ros-args")
    for f in (pdir / "ocp.yaml", pdir / f"{name}.yaml"):
        if f.exists():
            cmd += ["--params-file", str(f)]
    if overrides:
        if override_file is None:
            override_file = Path(tempfile.mkdtemp(prefix="plannetx_params_")) / f"{name}.yaml"
        override_file.parent.mkdir(parents=True, exist_ok=True)
        data = {fq(name): {"ros__parameters": {k: (list(v) if isinstance(v, tuple) else v)
                                                          for k, v in overrides.items()}}}
        override_file.write_text(yaml.safe_dump(data, sort_keys=False))
        cmd += ["--params-file", str(override_file)]
    return cmd


class NodeGroup:
    """Node processes sharing one domain; ``stop()`` ends them all (SIGINT, then SIGTERM, then SIGKILL)."""

    def __init__(self, domain_id: int, log_dir: Optional[Path] = None, params: Optional[Path] = None) -> None:
        self.env = ros_env(domain_id)
        self.domain_id = int(domain_id)
        self.log_dir = log_dir
        self.params = params
        self.procs: dict[str, subprocess.Popen] = {}
        self._logs: list[IO] = []
        self._tmp: Optional[Path] = None

    def start(self, name: str, overrides: Optional[Mapping[str, Any]] = None) -> subprocess.Popen:
        out: Any = None
        if self.log_dir is not None:
            self.log_dir.mkdir(parents=True, exist_ok=True)
            out = open(self.log_dir / f"{name}.log", "w")
            self._logs.append(out)
        ofile = None
        if overrides:
            self._tmp = self._tmp or Path(tempfile.mkdtemp(prefix="plannetx_launch_"))
            ofile = self._tmp / f"{name}.override.yaml"
        proc = subprocess.Popen(node_command(name, overrides, self.params, ofile), env=self.env, stdout=out,
                                stderr=subprocess.STDOUT if out else None, start_new_session=True)
        self.procs[name] = proc
        return proc

    def signal(self, sig: int) -> None:
        for p in self.procs.values():
            if p.poll() is None:
                p.send_signal(sig)

    def stop(self, timeout: float = 10.0, order: Sequence[str] = NODES) -> dict[str, int]:
        """Stop in ``order`` (SIGINT each, wait), escalating for any that hangs. Returns exit codes."""
        for name in order:
            p = self.procs.get(name)
            if p is None or p.poll() is not None:
                continue
            p.send_signal(signal.SIGINT)
            try:
                p.wait(timeout)
            except subprocess.TimeoutExpired:
                p.terminate()
                try:
                    p.wait(timeout)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
        for p in self.procs.values():
            if p.poll() is None:
                p.kill()
                p.wait()
        for f in self._logs:
            f.close()
        self._logs.clear()
        if self._tmp is not None:
            shutil.rmtree(self._tmp, ignore_errors=True)
            self._tmp = None
        return {n: p.returncode for n, p in self.procs.items()}

    def __enter__(self) -> "NodeGroup":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.stop()


class LoopResult(dict):
    """Exit codes {node: rc}; ``problems`` lists why the run is not a complete one (a node died, the
    scenario was cut off by the timeout or a signal); empty for a clean run."""

    def __init__(self, codes: Mapping[str, int], problems: Sequence[str]) -> None:
        super().__init__(codes)
        self.problems = list(problems)

    @property
    def ok(self) -> bool:
        return not self.problems and all(rc in (0, -signal.SIGINT, 130) for rc in self.values())


# The logger stops first (it drains until every topic is quiet): samples it has not taken yet are
# lost when their publisher's process exits.
STOP_ORDER = (NODES[0], NODES[2], NODES[1])


def run_loop(domain_id: int, scenario: str, seed: int, planner: str, bag: Optional[Path], mode: str = "lockstep",
             preload: Sequence[str] = (), extra: Optional[Mapping[str, Mapping[str, Any]]] = None,
             log_dir: Optional[Path] = None, exit_on_done: bool = True, timeout: Optional[float] = None,
             on_started: Any = None) -> dict[str, int]:
    """Start logger (if ``bag``), planner and player; wait for the player (or a stop signal / ``timeout``
    wall seconds); stop the rest. ``on_started(group)`` runs once all are started (e.g. to swap).
    Returns a :class:`LoopResult` (the exit codes, and the problems: a node that died, a cut-off run)."""
    extra = extra or {}
    stop = {"sig": None}

    def handler(sig: int, _frame: Any) -> None:
        stop["sig"] = sig

    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    group = NodeGroup(domain_id, log_dir)
    try:
        if bag is not None:
            group.start("mcap_logger", {"output": str(bag), **extra.get("mcap_logger", {})})
        p_over: dict[str, Any] = {"planner": planner, **extra.get("planner", {})}
        if preload:
            p_over["preload_planners"] = list(preload)
        group.start("planner", p_over)
        group.start("scenario_player", {"scenario": scenario, "seed": seed, "mode": mode, "exit_on_done": exit_on_done,
                                        "wait_for_subscribers": 2 if bag is not None else 1,
                                        "wait_for_logger": bag is not None,
                                        # the planner subscribes once its preload is built (all backends
                                        # by default: minutes on a loaded machine); never start without it
                                        "wait_for_planner_s": 600.0,
                                        **extra.get("scenario_player", {})})
        if on_started is not None:
            on_started(group)
        t_end = None if timeout is None else time.monotonic() + timeout
        player = group.procs["scenario_player"]
        problems: list[str] = []
        while stop["sig"] is None and player.poll() is None:
            died = [n for n, p in group.procs.items() if n != "scenario_player" and p.poll() is not None]
            if died:  # planner or logger died: stop everything
                problems += [f"{n} exited (code {group.procs[n].returncode}) before the scenario ended" for n in died]
                break
            if t_end is not None and time.monotonic() > t_end:
                problems.append(f"the scenario was cut off after {timeout:g} s (timeout)")
                break
            try:
                player.wait(0.1)
            except subprocess.TimeoutExpired:
                pass
        if stop["sig"] is not None and player.poll() is None and exit_on_done:
            problems.append(f"the scenario was cut off by signal {signal.Signals(stop['sig']).name}")
        rcs = group.stop(order=STOP_ORDER)
        if rcs.get("scenario_player") not in (0, None) and not problems:
            problems.append(f"scenario_player exited with code {rcs['scenario_player']}")
        for n, rc in rcs.items():
            if n != "scenario_player" and rc not in (0, -signal.SIGINT, 130):
                problems.append(f"{n} exited with code {rc}")
        return LoopResult(rcs, problems)
    finally:
        group.stop()
        for s, h in old.items():
            signal.signal(s, h)


def register(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", default="braking",
                   help="braking | speed_limit_down | speed_limit_up | cut_in (or <kind>_<seed>)")
    p.add_argument("--seed", type=int, default=0, help="scenario seed (default %(default)s)")
    p.add_argument("--planner", default="mpc", help="initial backend (see `plannetx-ros planners`)")
    p.add_argument("--preload", default="", help="comma-separated backends to build at start (default: all)")
    p.add_argument("--mode", default="lockstep", choices=("lockstep", "realtime"),
                   help="lockstep: the player waits for each plan; realtime: it runs at 1/t_d (default %(default)s)")
    p.add_argument("--bag", type=Path, default=None, help="bag folder to record (default bags/plannetx_<time>)")
    p.add_argument("--no-logger", action="store_true", help="do not record a bag")
    p.add_argument("--domain-id", type=int, default=int(os.environ.get("ROS_DOMAIN_ID", "0")),
                   help="ROS domain of the nodes ($ROS_DOMAIN_ID or 0)")
    p.add_argument("--keep-running", action="store_true",
                   help="keep the nodes running after the scenario (Ctrl-C stops)")
    p.add_argument("--step-period", type=float, default=0.0, help="lockstep pacing, s per step (wall)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if shutil.which("scenario_player") is None and not (Path(sys.executable).parent / "scenario_player").exists():
        print("note: console scripts not found next to python; using `python -m`", file=sys.stderr)
    from ..offline import check_bag, run_summary

    bag = None
    params_dir()  # fail now, in one line, when the parameters cannot be found
    if not args.no_logger:
        bag = args.bag or Path("bags") / time.strftime("plannetx_%Y%m%d_%H%M%S")
        if bag.exists():
            raise ValueError(f"bag folder {bag} already exists")
    preload = [s for s in args.preload.split(",") if s]
    result = run_loop(args.domain_id, args.scenario, args.seed, args.planner, bag, args.mode, preload,
                      {"scenario_player": {"min_step_period_s": args.step_period}}, exit_on_done=not args.keep_running)
    print("exit codes: " + ", ".join(f"{n}={rc}" for n, rc in result.items()))
    for p in result.problems:
        print(f"problem: {p}", file=sys.stderr)
    if bag is not None and bag.exists():
        try:
            check_bag(bag)
        except ValueError as exc:
            print(f"bag: {exc}", file=sys.stderr)
            return 1
        if not run_summary(bag).done:
            print("problem: the bag ends before the scenario did (cut off)", file=sys.stderr)
            return 1
        print(f"bag: {bag}  (inspect with `plannetx-ros bag-info {bag}`)")
    return 0 if result.ok else 1
