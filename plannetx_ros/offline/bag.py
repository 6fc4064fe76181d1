"""Bag inspection and per-run data, read with ``rosbags.highlevel.AnyReader`` (an independent reader).

Works on a rosbag2 folder (``metadata.yaml`` + MCAP files) or a bare ``.mcap`` file; a path that is
not a readable bag raises a one-line ``ValueError`` (:func:`plannetx_ros.offline.bagfile.check_bag`).
Message fields are decoded by ``msg_adapters`` (which accept rosbags' message objects as well as rclpy's).
"""
from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any, Iterator, Optional, Sequence

import numpy as np
import yaml

import msg_adapters as ma
from msg_adapters.topics import (
    CONTROLS_TOPIC,
    EGO_STATE_TOPIC,
    LEAD_PREDICTION_TOPIC,
    PLAN_TOPIC,
    PLANNER_STATUS_TOPIC,
    SCENARIO_STATUS_TOPIC,
    SPEED_LIMIT_TOPIC,
)
from plannetx_ros.core.types import SpeedLimit

from .bagfile import METADATA, check_bag


def _reader(path: Path):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    return AnyReader([Path(path)], default_typestore=get_typestore(Stores.ROS2_JAZZY))


def read_raw(path: str | Path, topics: Optional[Sequence[str]] = None) -> Iterator[tuple[str, str, int, bytes]]:
    """(topic, type, receive time ns, CDR bytes) in log-time order, optionally only ``topics``."""
    path = check_bag(path)
    with _reader(path) as r:
        conns = [c for c in r.connections if topics is None or c.topic in topics]
        for con, t, raw in r.messages(connections=conns):
            yield con.topic, con.msgtype, t, bytes(raw)


def read_messages(path: str | Path, topics: Optional[Sequence[str]] = None) -> Iterator[tuple[str, int, Any]]:
    """(topic, receive time ns, deserialized message) in log-time order, optionally only ``topics``."""
    path = check_bag(path)
    with _reader(path) as r:
        conns = [c for c in r.connections if topics is None or c.topic in topics]
        for con, t, raw in r.messages(connections=conns):
            yield con.topic, t, r.deserialize(raw, con.msgtype)


def custom_data(path: str | Path) -> dict[str, str]:
    """``metadata.yaml`` custom_data of a bag folder ({} for a bare file or none)."""
    meta = Path(path) / METADATA
    if not meta.exists():
        return {}
    info = (yaml.safe_load(meta.read_text()) or {}).get("rosbag2_bagfile_information", {})
    return {str(k): str(v) for k, v in (info.get("custom_data") or {}).items()}


@dataclasses.dataclass(frozen=True)
class BagInfo:
    """Topics {name: (type, count)}, start/end receive time (ns), duration (s), planner switches
    [(stamp ns, 'old->new')] (the ``switch`` events of ``planner/status``; without any, the changes of
    backend between consecutive plans), the backend sequence of the plans, and custom_data."""

    path: str
    topics: dict[str, tuple[str, int]]
    start_ns: int
    end_ns: int
    switches: list[tuple[int, str]]
    backends: list[str]
    custom: dict[str, str] = dataclasses.field(default_factory=dict)

    @property
    def duration_s(self) -> float:
        return (self.end_ns - self.start_ns) * 1e-9

    @property
    def total(self) -> int:
        return sum(c for _, c in self.topics.values())

    def format(self) -> str:
        lines = [f"bag:       {self.path}", f"duration:  {self.duration_s:.3f} s", f"messages:  {self.total}",
                 "topics:"]
        width = max((len(t) for t in self.topics), default=10)
        for topic, (typ, count) in sorted(self.topics.items()):
            lines.append(f"  {topic:<{width}}  {count:>7d}  {typ}")
        lines.append(f"planner switches: {len(self.switches)}")
        for stamp, text in self.switches:
            lines.append(f"  at stamp {stamp * 1e-9:.3f} s: {text}")
        if self.backends:
            lines.append("backends used: " + ", ".join(f"{b} ({self.backends.count(b)} plans)"
                                                       for b in dict.fromkeys(self.backends)))
        prov = self.custom.get("plannetx.backends")
        if prov:
            try:
                for b, v in json.loads(prov).items():
                    lines.append(f"  {b}: ocp {v.get('ocp_hash', '?')}"
                                 + (f", checkpoint {v.get('checkpoint', '')} {v['checkpoint_hash']}"
                                    if v.get("checkpoint_hash") else ""))
            except (ValueError, AttributeError):
                lines.append(f"  provenance: {prov}")
        return "\n".join(lines)


def bag_info(path: str | Path) -> BagInfo:
    """Topics, types, counts, duration, planner switches and provenance; ValueError (one line) for a
    path that is not a readable bag."""
    path = check_bag(path)
    with _reader(path) as r:
        topics: dict[str, tuple[str, int]] = {}
        for c in r.connections:
            typ, n = topics.get(c.topic, (c.msgtype, 0))
            topics[c.topic] = (typ, n + c.msgcount)
        start, end = r.start_time, r.end_time
    switches, backends = _switches(path)
    if not any(n for _, n in topics.values()):
        start = end = 0
    return BagInfo(str(path), topics, int(start), int(end), switches, backends, custom_data(path))


def _switches(path: Path) -> tuple[list[tuple[int, str]], list[str]]:
    """Switches [(stamp ns, 'old->new')] and the backend of every plan. A ``switch`` event carries no
    scenario stamp, so it is dated by the first plan after it (where it landed), else by the last plan
    before it; without switch events, the backend changes between consecutive plans are the switches."""
    backends: list[str] = []
    events: list[list] = []  # [stamp or None, text]
    derived: list[tuple[int, str]] = []
    prev = None
    last_stamp = 0
    for _, _t, msg in read_messages(path, [PLANNER_STATUS_TOPIC]):
        try:
            values, stamp = ma.msg_to_status(msg)
        except ValueError:
            continue
        if values.get("event") == "switch":
            events.append([None, values.get("last_switch", "?")])
            continue
        if values.get("event") != "plan":
            continue
        for e in events:
            if e[0] is None:
                e[0] = stamp
        last_stamp = stamp
        b = values.get("backend", "")
        backends.append(b)
        if prev is not None and b != prev:
            derived.append((stamp, f"{prev}->{b}"))
        prev = b
    switches = [(last_stamp if s is None else s, w) for s, w in events]
    return (switches or derived), backends


# ---------------------------------------------------------------------------------------- runs
@dataclasses.dataclass
class BagRun:
    """Everything a closed-loop (or replayed) run left in its bag, keyed by the ego-state stamp (ns).

    ego {stamp: (4,) [s, v, a, j]}; lead {stamp: (N+1, 3) or None}; limit {stamp: SpeedLimit in force
    for that ego state (the k-th speed limit for the k-th ego state when their counts match, as the
    scenario player publishes them, else the latest one logged before it)}; plans {stamp: (N+1, 4)};
    controls {stamp: (N,)}; status {stamp: planner status values of the plan}; events [(receive ns, values)]
    (switches, invalid inputs); scenario: the last ``scenario/status`` values; custom: metadata custom_data.
    """

    path: str
    ego: dict[int, np.ndarray]
    lead: dict[int, Optional[np.ndarray]]
    limit: dict[int, SpeedLimit]
    plans: dict[int, np.ndarray]
    controls: dict[int, np.ndarray]
    status: dict[int, dict[str, str]]
    events: list[tuple[int, dict[str, str]]]
    scenario: dict[str, str]
    custom: dict[str, str]

    @property
    def stamps(self) -> np.ndarray:
        """(K+1,) ego stamps in order [ns]."""
        return np.array(sorted(self.ego), dtype=np.int64)

    @property
    def name(self) -> str:
        return Path(self.path).name

    def backends(self) -> list[str]:
        return [self.status[s].get("backend", "?") for s in sorted(self.status)]

    def solve_times(self) -> np.ndarray:
        return np.array([float(self.status[s].get("solve_time_s", "nan")) for s in sorted(self.status)])


def load_run(path: str | Path) -> BagRun:
    """Read a run's inputs, plans, controls and statuses back from its bag (ValueError if not a bag)."""
    path = check_bag(path)
    ego: dict[int, np.ndarray] = {}
    lead: dict[int, Optional[np.ndarray]] = {}
    limit_at: dict[int, SpeedLimit] = {}
    plans: dict[int, np.ndarray] = {}
    controls: dict[int, np.ndarray] = {}
    status: dict[int, dict[str, str]] = {}
    events: list[tuple[int, dict[str, str]]] = []
    scen: dict[str, str] = {}
    limit: Optional[SpeedLimit] = None
    ego_order: list[int] = []
    limits: list[SpeedLimit] = []
    for topic, t, msg in read_messages(path):
        try:
            if topic == EGO_STATE_TOPIC:
                x, stamp = ma.msg_to_state(msg)
                ego[stamp] = x
                ego_order.append(stamp)
                if limit is not None:
                    limit_at[stamp] = limit
            elif topic == LEAD_PREDICTION_TOPIC:
                pts = list(msg.points)
                lead[ma.msg_stamp_ns(msg)] = (np.array([[p.positions[0], p.velocities[0], p.accelerations[0]]
                                                        for p in pts]) if pts else None)
            elif topic == SPEED_LIMIT_TOPIC:
                limit = ma.msg_to_speed_limit(msg)
                limits.append(limit)
            elif topic == PLAN_TOPIC:
                X, stamp = ma.msg_to_plan_states(msg)
                plans[stamp] = X
            elif topic == CONTROLS_TOPIC:
                U, stamp = ma.msg_to_controls(msg)
                controls[stamp] = U
            elif topic == PLANNER_STATUS_TOPIC:
                values, stamp = ma.msg_to_status(msg)
                if values.get("event") == "plan":
                    status[stamp] = values
                else:
                    events.append((t, values))
            elif topic == SCENARIO_STATUS_TOPIC:
                scen, _ = ma.msg_to_status(msg, ma.PLAYER_STATUS_NAME)
        except ValueError:
            continue
    if len(limits) == len(ego_order):  # published in pairs (the scenario player): pair by order
        limit_at = dict(zip(ego_order, limits))
    return BagRun(str(path), ego, lead, limit_at, plans, controls, status, events, scen, custom_data(path))


@dataclasses.dataclass
class RunSummary:
    """One closed-loop run read back from its bag.

    stamps (K,) ns and ego (K, 4) in stamp order; plans {stamp: (backend, solve_time_s, success)};
    scenario facts from the last ``scenario/status``; gaps (K,) m to the lead's first predicted point
    (inf = no lead); speed excess over the limit at the ego position (m/s).
    """

    path: str
    scenario: str
    stamps: np.ndarray
    ego: np.ndarray
    gaps: np.ndarray
    plans: dict[int, tuple[str, float, bool]]
    switches: list[tuple[int, str]]
    collision: bool
    timeouts: int
    done: bool
    max_speed_excess: float

    def row(self) -> dict[str, Any]:
        """Flat table row."""
        solve: dict[str, list[float]] = {}
        for backend, dt, _ in self.plans.values():
            solve.setdefault(backend, []).append(dt)
        gaps = self.gaps[np.isfinite(self.gaps)]
        return {
            "run": Path(self.path).name, "scenario": self.scenario, "steps": int(len(self.stamps)),
            "plans": len(self.plans), "backends": "+".join(solve),
            "switch_at_s": ";".join(f"{s * 1e-9:.1f}" for s, _ in self.switches) or "-",
            "failed_plans": sum(1 for _, _, ok in self.plans.values() if not ok),
            "median_solve_ms": {b: 1e3 * float(np.median(v)) for b, v in solve.items()},
            "collision": self.collision, "min_gap_m": float(gaps.min()) if gaps.size else math.inf,
            "max_speed_excess_mps": self.max_speed_excess, "timeouts": self.timeouts, "done": self.done,
            "final_v_mps": float(self.ego[-1, 1]) if len(self.ego) else math.nan,
            "mean_abs_a": float(np.mean(np.abs(self.ego[:, 2]))) if len(self.ego) else math.nan,
        }


def run_summary(path: str | Path) -> RunSummary:
    """Read a closed-loop run (player + planner topics) back from its bag."""
    run = load_run(path)
    stamps = run.stamps
    X = np.array([run.ego[s] for s in stamps]).reshape(-1, 4)
    gaps = np.array([(run.lead[s][0, 0] - run.ego[s][0]) if run.lead.get(s) is not None else math.inf for s in stamps])
    excess = max([float(run.ego[s][1] - run.limit[s].at(run.ego[s][0])) for s in stamps if s in run.limit] + [0.0])
    plans = {s: (v.get("backend", "?"), float(v.get("solve_time_s", "nan")), v.get("success") == "true")
             for s, v in run.status.items()}
    switches, _ = _switches(Path(run.path))
    scen = run.scenario
    return RunSummary(run.path, scen.get("scenario", "?"), stamps, X, gaps, plans, switches,
                      scen.get("collision") == "true", int(scen.get("timeouts", "0")), scen.get("done") == "true",
                      excess)


def compare_runs(a: RunSummary, b: RunSummary) -> dict[str, float]:
    """RMS differences of the driven s, v, a over the common stamps (the paper's closed-loop distances,
    ``core.evaluation.metrics.trajectory_distance``)."""
    from plannetx_ros.core.evaluation.metrics import trajectory_distance

    common = np.intersect1d(a.stamps, b.stamps)
    if common.size == 0:
        raise ValueError("runs share no stamps")
    d = trajectory_distance(a.ego[np.searchsorted(a.stamps, common)], b.ego[np.searchsorted(b.stamps, common)])
    return {"steps": int(common.size), "rms_s": d[0], "rms_v": d[1], "rms_a": d[2]}
