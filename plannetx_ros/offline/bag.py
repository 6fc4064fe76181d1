"""Bag inspection and per-run summaries, read with ``rosbags.highlevel.AnyReader``.

Works on a rosbag2 folder (``metadata.yaml`` + MCAP) or a bare ``.mcap`` file. Message fields are
decoded by ``msg_adapters`` (which accept rosbags' message objects as well as rclpy's).
"""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any, Iterator, Optional, Sequence

import numpy as np

import msg_adapters as ma
from msg_adapters.topics import (EGO_STATE_TOPIC, LEAD_PREDICTION_TOPIC, PLANNER_STATUS_TOPIC, SCENARIO_STATUS_TOPIC,
                                 SPEED_LIMIT_TOPIC)


def _reader(path: Path):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    return AnyReader([Path(path)], default_typestore=get_typestore(Stores.ROS2_JAZZY))


def read_messages(path: str | Path, topics: Optional[Sequence[str]] = None) -> Iterator[tuple[str, int, Any]]:
    """(topic, receive time ns, deserialized message) in log-time order, optionally only ``topics``."""
    with _reader(Path(path)) as r:
        conns = [c for c in r.connections if topics is None or c.topic in topics]
        for con, t, raw in r.messages(connections=conns):
            yield con.topic, t, r.deserialize(raw, con.msgtype)


@dataclasses.dataclass(frozen=True)
class BagInfo:
    """Topics {name: (type, count)}, start/end receive time (ns), duration (s), planner switches
    [(plan stamp ns, 'old->new')], and the backend sequence of the planner statuses."""

    path: str
    topics: dict[str, tuple[str, int]]
    start_ns: int
    end_ns: int
    switches: list[tuple[int, str]]
    backends: list[str]

    @property
    def duration_s(self) -> float:
        return (self.end_ns - self.start_ns) * 1e-9

    @property
    def total(self) -> int:
        return sum(c for _, c in self.topics.values())

    def format(self) -> str:
        lines = [f"bag:       {self.path}", f"duration:  {self.duration_s:.3f} s", f"messages:  {self.total}", "topics:"]
        width = max((len(t) for t in self.topics), default=10)
        for topic, (typ, count) in sorted(self.topics.items()):
            lines.append(f"  {topic:<{width}}  {count:>7d}  {typ}")
        lines.append(f"planner switches: {len(self.switches)}")
        for stamp, text in self.switches:
            lines.append(f"  at stamp {stamp * 1e-9:.3f} s: {text}")
        if self.backends:
            lines.append("backends used: " + ", ".join(f"{b} ({self.backends.count(b)} plans)" for b in dict.fromkeys(self.backends)))
        return "\n".join(lines)


def bag_info(path: str | Path) -> BagInfo:
    """Topics, types, counts, duration and the planner switches visible in ``planner/status``."""
    path = Path(path)
    if not path.exists():
        raise ValueError(f"bag {path} does not exist")
    with _reader(path) as r:
        topics = {c.topic: (c.msgtype, 0) for c in r.connections}
        counts = {c.topic: c.msgcount for c in r.connections}
        for c in r.connections:
            topics[c.topic] = (c.msgtype, topics[c.topic][1] + counts[c.topic])
        start, end = r.start_time, r.end_time
    switches, backends = _switches(path)
    if not any(topics[t][1] for t in topics):
        start = end = 0
    return BagInfo(str(path), topics, int(start), int(end), switches, backends)


def _switches(path: Path) -> tuple[list[tuple[int, str]], list[str]]:
    backends: list[str] = []
    switches: list[tuple[int, str]] = []
    prev = None
    for _, _, msg in read_messages(path, [PLANNER_STATUS_TOPIC]):
        try:
            values, stamp = ma.msg_to_status(msg)
        except ValueError:
            continue
        if values.get("event") != "plan":
            continue
        b = values.get("backend", "")
        backends.append(b)
        if prev is not None and b != prev:
            switches.append((stamp, f"{prev}->{b}"))
        prev = b
    return switches, backends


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
        solve = {}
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
    path = Path(path)
    ego: dict[int, np.ndarray] = {}
    lead: dict[int, Optional[np.ndarray]] = {}
    plans: dict[int, tuple[str, float, bool]] = {}
    limit = None
    excess = 0.0
    scen: dict[str, str] = {}
    for topic, _, msg in read_messages(path):
        try:
            if topic == EGO_STATE_TOPIC:
                x, stamp = ma.msg_to_state(msg)
                ego[stamp] = x
                if limit is not None:
                    excess = max(excess, float(x[1] - limit.at(x[0])))
            elif topic == LEAD_PREDICTION_TOPIC:
                pts = list(msg.points)
                lead[ma.msg_stamp_ns(msg)] = (np.array([[p.positions[0], p.velocities[0], p.accelerations[0]]
                                                        for p in pts]) if pts else None)
            elif topic == SPEED_LIMIT_TOPIC:
                limit = ma.msg_to_speed_limit(msg)
            elif topic == PLANNER_STATUS_TOPIC:
                values, stamp = ma.msg_to_status(msg)
                if values.get("event") == "plan":
                    plans[stamp] = (values.get("backend", "?"), float(values.get("solve_time_s", "nan")),
                                    values.get("success") == "true")
            elif topic == SCENARIO_STATUS_TOPIC:
                scen, _ = ma.msg_to_status(msg, ma.PLAYER_STATUS_NAME)
        except ValueError:
            continue
    stamps = np.array(sorted(ego), dtype=np.int64)
    X = np.array([ego[s] for s in stamps]).reshape(-1, 4)
    gaps = np.array([(lead[s][0, 0] - ego[s][0]) if lead.get(s) is not None else math.inf for s in stamps])
    switches, _ = _switches(path)
    return RunSummary(str(path), scen.get("scenario", "?"), stamps, X, gaps, plans, switches,
                      scen.get("collision") == "true", int(scen.get("timeouts", "0")), scen.get("done") == "true",
                      max(excess, 0.0))


def compare_runs(a: RunSummary, b: RunSummary) -> dict[str, float]:
    """RMS differences of the driven s, v, a over the common stamps (the paper's closed-loop distances)."""
    common = np.intersect1d(a.stamps, b.stamps)
    if common.size == 0:
        raise ValueError("runs share no stamps")
    ia = np.searchsorted(a.stamps, common)
    ib = np.searchsorted(b.stamps, common)
    d = a.ego[ia] - b.ego[ib]
    return {"steps": int(common.size), **{f"rms_{n}": float(np.sqrt(np.mean(d[:, i] ** 2)))
                                          for i, n in enumerate(("s", "v", "a"))}}
