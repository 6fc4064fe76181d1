"""The ``bag_player`` node (``/plannetx/bag_player``): publishes a bag's recorded topics with their
recorded timing and QoS, so a live planner (any backend) re-plans a recorded drive and the logger
records its answers: what ``ros2 bag play`` does, for installs without the ROS CLI.

The bag is read with ``rosbags`` (the exact recorded CDR bytes are published, never re-serialized).
Message i is published at wall time ``start + (t_i - t_start) / rate``, t_i its recorded log time and
t_start the bag's first log time plus ``start_offset_s``. ``topics`` selects what is played (default:
the scenario inputs and ``/clock``, so a live planner answers instead of the recorded one; ``["*"]``
= every recorded topic); each topic is published with the first QoS profile its recorded publishers
offered (``offered_qos_profiles``), else the interface QoS. ``clock_hz`` > 0 publishes the bag's
playback time (recorded log time) on ``/clock`` at that rate (for a bag without a recorded
``/clock``). ``loop`` starts again at the end. Before the first message the node waits until every
played topic has ``wait_for_subscribers`` matched subscriptions and a live logger (``wait_for_logger``)
reports a matched publisher on every played topic it records and, while a planner publishes, on
``planner/plan`` (at most ``wait_timeout_s``).

A live planner answers more slowly than the recorded log times may follow each other: the logger
stamps a message when its callback runs, so after a stall of the logger a run's ego states sit in
the bag a few milliseconds apart, and a planner whose input queue (keep-last ``qos_depth``) fills
up while it solves loses the oldest ones. With ``wait_for_plans`` (while a planner publishes
``planner/plan``), the player therefore publishes nothing after an ego state until the plan with its
stamp arrived (at most ``plan_timeout_s``); the rest of the schedule moves by that wait. After the
last message it keeps its publishers until every subscription acknowledged every sample, the last
ego state got its plan and, with ``wait_for_logger`` (while ``mcap_logger/status`` has a publisher),
the logger reports every message this node published and every plan it received (at most
``end_timeout_s``; then it names what is missing): a sample a subscriber has not taken yet is lost
when its publisher's process exits.
"""
from __future__ import annotations

import dataclasses
import time
from typing import Any, Optional

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from trajectory_msgs.msg import JointTrajectory

import msg_adapters as ma
from msg_adapters.topics import (
    CLOCK,
    CLOCK_TYPE,
    EGO_STATE_TOPIC,
    LEAD_PREDICTION_TOPIC,
    LOGGER_STATUS_TOPIC,
    NAMESPACE,
    PLAN_TOPIC,
    SCENARIO_STATUS_TOPIC,
    SPEED_LIMIT_TOPIC,
    interface_qos,
    logger_status_qos,
    message_class,
)

from ._common import descriptor

BAG_PLAYER_NODE = "bag_player"
DEFAULT_PLAY_TOPICS = (EGO_STATE_TOPIC, LEAD_PREDICTION_TOPIC, SPEED_LIMIT_TOPIC, SCENARIO_STATUS_TOPIC, CLOCK)


@dataclasses.dataclass(frozen=True)
class BagPlayerConfig:
    """bag: bag folder or .mcap file; rate: playback speed factor (> 0); start_offset_s [s]: skip the
    bag's first seconds; loop: play again at the end; topics: fully qualified names to play ('*' =
    all); clock_hz [Hz]: publish the playback time on /clock (0 = off); wait_for_subscribers: start
    once every played topic has this many subscriptions; wait_timeout_s [s, wall]: start anyway after
    this; wait_for_plans: publish nothing after an ego state until a live planner's plan with its stamp
    arrived; plan_timeout_s [s, wall]: the longest such wait; wait_for_logger: at the start, wait until
    a live logger sees a publisher on the played topics and on planner/plan (at most wait_timeout_s);
    at the end, until it reports every message published and every plan received; end_timeout_s [s, wall]: the
    longest wait after the last message (acknowledgements, last plan, logger); exit_on_done: exit at
    the end."""

    bag: str = ""
    rate: float = 1.0
    start_offset_s: float = 0.0
    loop: bool = False
    topics: tuple[str, ...] = DEFAULT_PLAY_TOPICS
    clock_hz: float = 0.0
    wait_for_subscribers: int = 0
    wait_timeout_s: float = 30.0
    wait_for_plans: bool = True
    plan_timeout_s: float = 5.0
    wait_for_logger: bool = True
    end_timeout_s: float = 30.0
    exit_on_done: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "topics", tuple(self.topics))
        if not self.bag:
            raise ValueError("bag: a bag folder or .mcap file is required")
        if not self.topics:
            raise ValueError("topics: must not be empty (use ['*'] for every recorded topic)")
        for name, lo, hi in (("rate", 1e-3, 1e3), ("start_offset_s", 0.0, 1e9), ("clock_hz", 0.0, 1e4),
                             ("wait_timeout_s", 0.0, 3600.0), ("plan_timeout_s", 0.0, 3600.0),
                             ("end_timeout_s", 0.0, 3600.0)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not lo <= v <= hi:
                raise ValueError(f"{name}: must be a number in [{lo}, {hi}], got {v!r}")
        if isinstance(self.wait_for_subscribers, bool) or not isinstance(self.wait_for_subscribers, int) \
                or self.wait_for_subscribers < 0:
            raise ValueError(f"wait_for_subscribers: must be an int >= 0, got {self.wait_for_subscribers!r}")
        for name in ("loop", "wait_for_plans", "wait_for_logger", "exit_on_done"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name}: must be a bool, got {getattr(self, name)!r}")


def qos_from_recorded(profiles: Any) -> QoSProfile:
    """The rclpy QoS of the first recorded offered profile (rosbags ``Qos``), else the interface QoS.

    A profile read from the ROS graph (what the logger and rosbag2 record) has history ``unknown`` and
    depth 0: discovery does not carry them. Those two then come from the interface QoS (keep-last 10):
    a keep-last(1) writer may replace a reliable sample before a busy reader has it."""
    if not profiles:
        return interface_qos()
    q = profiles[0]
    base = interface_qos()
    if q.history.name == "KEEP_ALL":
        history, depth = HistoryPolicy.KEEP_ALL, max(int(q.depth), 1)
    elif q.history.name == "KEEP_LAST" and int(q.depth) > 0:
        history, depth = HistoryPolicy.KEEP_LAST, int(q.depth)
    else:
        history, depth = base.history, base.depth
    return QoSProfile(history=history, depth=depth,
                      reliability=ReliabilityPolicy.BEST_EFFORT if q.reliability.name == "BEST_EFFORT"
                      else ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if q.durability.name == "TRANSIENT_LOCAL"
                      else DurabilityPolicy.VOLATILE)


def load_bag(path: str, topics: tuple[str, ...]) -> tuple[list[tuple[str, int, bytes]], dict[str, tuple[str, Any]]]:
    """The selected messages [(topic, log ns, CDR)] in log order and {topic: (type, offered QoS list)}."""
    from plannetx_ros.offline.bag import _reader
    from plannetx_ros.offline.bagfile import check_bag

    bag = check_bag(path)
    with _reader(bag) as r:
        conns = [c for c in r.connections if "*" in topics or c.topic in topics]
        if not conns:
            raise ValueError(f"{path}: none of the topics {list(topics)} is in the bag "
                             f"(it has {sorted({c.topic for c in r.connections})})")
        meta = {c.topic: (c.msgtype, getattr(c.ext, "offered_qos_profiles", [])) for c in conns}
        msgs = [(c.topic, t, bytes(raw)) for c, t, raw in r.messages(connections=conns)]
    return msgs, meta


class BagPlayerNode(Node):
    """Publishes a bag's messages on their recorded schedule (``step()`` does the work; main() loops)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(BAG_PLAYER_NODE, namespace=kwargs.pop("namespace", NAMESPACE), **kwargs)
        ro = dict(read_only=True)
        d = self.declare_parameter
        d("bag", "", descriptor("bag folder (metadata.yaml + .mcap) or .mcap file to play", **ro))
        d("rate", 1.0, descriptor("playback speed factor", float_range=(1e-3, 1e3), **ro))
        d("start_offset_s", 0.0, descriptor("skip the bag's first seconds", float_range=(0.0, 1e9), **ro))
        d("loop", False, descriptor("play again from the start at the end", **ro))
        d("topics", list(DEFAULT_PLAY_TOPICS), descriptor("fully qualified topics to play ('*' = all)", **ro))
        d("clock_hz", 0.0, descriptor("publish the playback time on /clock at this rate (0 = off)",
                                      float_range=(0.0, 1e4), **ro))
        d("wait_for_subscribers", 0, descriptor("start once every played topic has this many subscriptions",
                                                int_range=(0, 100), **ro))
        d("wait_timeout_s", 30.0, descriptor("start anyway after this wall time", float_range=(0.0, 3600.0), **ro))
        d("wait_for_plans", True, descriptor("while a planner publishes planner/plan, publish nothing after an ego "
                                             "state until the plan with its stamp arrived", **ro))
        d("plan_timeout_s", 5.0, descriptor("the longest wait for the plan of an ego state (wall s)",
                                            float_range=(0.0, 3600.0), **ro))
        d("wait_for_logger", True, descriptor("while mcap_logger/status has a publisher, start once the logger sees "
                                              "the played topics and planner/plan, exit only once it reports every "
                                              "message published and every plan received", **ro))
        d("end_timeout_s", 30.0, descriptor("the longest wait after the last message for acknowledgements, the last "
                                            "plan and the logger (wall s)", float_range=(0.0, 3600.0), **ro))
        d("exit_on_done", True, descriptor("exit when the bag has been played (not with loop)", **ro))
        names = [f.name for f in dataclasses.fields(BagPlayerConfig)]
        self.config = BagPlayerConfig(**{n: self.get_parameter(n).value for n in names})
        self.messages, meta = load_bag(self.config.bag, self.config.topics)
        self.pubs = {topic: self.create_publisher(message_class(typ), topic, qos_from_recorded(qos))
                     for topic, (typ, qos) in meta.items()}
        self.pub_clock = None
        if self.config.clock_hz > 0:
            self.pub_clock = self.pubs.get(CLOCK) or self.create_publisher(
                message_class(CLOCK_TYPE), CLOCK, interface_qos())
        first = self.messages[0][1] if self.messages else 0
        self.t_start_ns = first + int(round(self.config.start_offset_s * 1e9))
        self._selected = [m for m in self.messages if m[1] >= self.t_start_ns]
        if not self._selected:
            raise ValueError(f"start_offset_s: {self.config.start_offset_s:g} s is past the bag's end")
        self.published: dict[str, int] = {t: 0 for t in self.pubs}
        # the header stamp of every selected ego state (None for other topics): what a plan answers
        self._ego_stamps = [ma.msg_stamp_ns(deserialize_message(raw, JointTrajectory)) if topic == EGO_STATE_TOPIC
                            else None for topic, _, raw in self._selected]
        self.plan_stamps: set[int] = set()  # stamps of the plans received
        self.plans_received = 0
        self.unanswered: list[int] = []     # ego stamps whose plan did not come within plan_timeout_s
        self._await: Optional[tuple[int, float]] = None  # (ego stamp, wall time published) awaiting its plan
        self.sub_plan = self.create_subscription(JointTrajectory, PLAN_TOPIC, self._on_plan, interface_qos(1000))
        self._logger_counts: Optional[dict[str, int]] = None  # the latest mcap_logger/status counts
        self._logger_connected: set[str] = set()              # ... and its topics with a matched publisher
        self._logger_base: dict[str, int] = {}                # ... when playback started
        self.sub_logger = self.create_subscription(DiagnosticArray, LOGGER_STATUS_TOPIC, self._on_logger_status,
                                                   logger_status_qos())
        self.loops = 0
        self._i = 0
        self._wall0: Optional[float] = None
        self._next_clock = 0.0
        self._waiting_since = time.monotonic()
        self._done_at: Optional[float] = None
        self.finished = False
        span = (self._selected[-1][1] - self.t_start_ns) * 1e-9
        self.get_logger().info(f"playing {len(self._selected)} messages on {len(self.pubs)} topic(s) from "
                               f"{self.config.bag} ({span:.2f} s recorded, rate {self.config.rate:g})")

    def _on_plan(self, msg: JointTrajectory) -> None:
        try:
            self.plan_stamps.add(ma.msg_stamp_ns(msg))
        except ValueError:
            return
        self.plans_received += 1

    def _on_logger_status(self, msg: DiagnosticArray) -> None:
        try:
            counts, connected, _ = ma.msg_to_logger_status(msg)
        except (ValueError, KeyError):
            return
        self._logger_counts, self._logger_connected = counts, connected

    def _logger_live(self) -> bool:
        return self.config.wait_for_logger and self.sub_logger.get_publisher_count() > 0

    def logger_unconnected(self) -> list[str]:
        """The topics a live logger records that it has no matched publisher on yet, of those this
        playback makes it record: the played topics and, while a planner publishes, ``planner/plan``.
        Each node discovers the others' endpoints on its own, so seeing the planner's inputs does not
        mean the logger already sees the planner's plan publisher: a plan published before it does is
        not delivered to the logger (volatile). Empty without a live logger."""
        if not self._logger_live() or self._logger_counts is None:
            return []
        want = list(self.pubs)
        if self.sub_plan.get_publisher_count() > 0:
            want.append(PLAN_TOPIC)
        return [t for t in want if t in self._logger_counts and t not in self._logger_connected]

    def _ready(self) -> bool:
        n = self.config.wait_for_subscribers
        # a live logger's latched status gives the counts this playback's messages add to
        logger_known = not self._logger_live() or self._logger_counts is not None
        unconnected = self.logger_unconnected()
        if all(p.get_subscription_count() >= n for p in self.pubs.values()) and logger_known and not unconnected:
            return True
        if time.monotonic() - self._waiting_since > self.config.wait_timeout_s:
            lacking = [f"{n} subscriber(s) on every topic"] if n else []
            if not logger_known:
                lacking.append("the logger's status")
            lacking += [f"the logger connected to {t}" for t in unconnected]
            self.get_logger().warning(f"starting after {self.config.wait_timeout_s:g} s without "
                                      + ", ".join(lacking or ["its subscribers"]))
            return True
        return False

    @property
    def started(self) -> bool:
        """True once playback began (the subscribers were there or the wait timed out)."""
        return self._wall0 is not None

    def playback_ns(self, now: float) -> int:
        """The bag time being played at monotonic wall time ``now``."""
        return self.t_start_ns + int((now - (self._wall0 or now)) * self.config.rate * 1e9)

    def _waiting_for_plan(self, now: float) -> bool:
        """True while the last published ego state awaits its plan (released by the plan, a timeout or
        the planner leaving the graph); on release the rest of the schedule moves by the time waited."""
        if self._await is None:
            return False
        stamp, since = self._await
        if stamp not in self.plan_stamps:
            if self.sub_plan.get_publisher_count() > 0 and now - since < self.config.plan_timeout_s:
                return True
            self.unanswered.append(stamp)
            self.get_logger().warning(f"no plan for the ego state with stamp {stamp} after {now - since:.2f} s")
        self._await = None
        if self._wall0 is not None and self._i < len(self._selected):
            late = now - self._due(self._i)
            if late > 0:
                self._wall0 += late
        return False

    def _due(self, i: int) -> float:
        return (self._wall0 or 0.0) + (self._selected[i][1] - self.t_start_ns) * 1e-9 / self.config.rate

    def missing_at_end(self) -> list[str]:
        """What the end of playback still waits for: unacknowledged topics, the last plan, the logger's counts."""
        missing = [f"{t} not acknowledged" for t, p in self.pubs.items()
                   if not p.wait_for_all_acked(Duration(seconds=0))]
        if self._await is not None:
            missing.append(f"the plan of the ego state with stamp {self._await[0]}")
        if self._logger_live() and self._logger_counts is not None:
            want = dict(self.published)
            want[PLAN_TOPIC] = want.get(PLAN_TOPIC, 0) + self.plans_received
            for t, n in want.items():
                if t in self._logger_counts:  # a topic the logger records
                    got = self._logger_counts[t] - self._logger_base.get(t, 0)
                    if got < n:
                        missing.append(f"logger has {got}/{n} of {t}")
        return missing

    def step(self) -> float:
        """Publish what is due; returns the wall seconds until the next thing is due."""
        now = time.monotonic()
        if self.finished:
            return 0.1
        if self._wall0 is None:
            if not self._ready():
                return 0.02
            self._wall0 = now
            self._logger_base = dict(self._logger_counts or {})
        if self._done_at is not None:
            self._waiting_for_plan(now)
            missing = self.missing_at_end()
            if not missing:
                self.finished = True
            elif now - self._done_at >= self.config.end_timeout_s:
                self.get_logger().warning(f"exiting after {self.config.end_timeout_s:g} s without: "
                                          + "; ".join(missing))
                self.finished = True
            return 0.005
        while self._i < len(self._selected) and not self._waiting_for_plan(now):
            topic, t, raw = self._selected[self._i]
            if self._due(self._i) > now:
                break
            self.pubs[topic].publish(raw)
            self.published[topic] += 1
            stamp = self._ego_stamps[self._i]
            if stamp is not None and self.config.wait_for_plans and self.sub_plan.get_publisher_count() > 0:
                self._await = (stamp, time.monotonic())
            self._i += 1
        if self.pub_clock is not None and now >= self._next_clock:
            self.pub_clock.publish(ma.clock_msg(self.playback_ns(now)))
            self._next_clock = now + 1.0 / self.config.clock_hz
        if self._i >= len(self._selected):
            if self.config.loop:
                if self._waiting_for_plan(now):
                    return 0.005
                self.loops += 1
                self._i = 0
                self._wall0 = now
                return 0.0
            self._done_at = now
            self.get_logger().info(f"played {sum(self.published.values())} messages: "
                                   + ", ".join(f"{k}={v}" for k, v in self.published.items()))
            return 0.005
        if self._await is not None:
            return 0.005
        wait = self._due(self._i) - time.monotonic()
        if self.pub_clock is not None:
            wait = min(wait, self._next_clock - time.monotonic())
        return max(wait, 0.0)

    def done(self) -> bool:
        return self.finished and self.config.exit_on_done


def _spin_player(node: BagPlayerNode, executor: Any) -> None:
    while rclpy.ok() and not node.done():
        wait = node.step()
        executor.spin_once(timeout_sec=min(max(wait, 0.0), 0.05))


def main(args: Optional[list[str]] = None) -> int:
    """Console script ``bag_player`` (``ros2 run plannetx_ros bag_player --ros-args -p bag:=PATH``):
    plays the bag, exits 0 at its end (2 with one line for an invalid configuration or bag)."""
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    rclpy.init(args=args)
    node: Optional[BagPlayerNode] = None
    rc = 0
    try:
        node = BagPlayerNode()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        _spin_player(node, executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ValueError as exc:
        rclpy.logging.get_logger(BAG_PLAYER_NODE).fatal(f"invalid configuration: {exc}")
        rc = 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return rc


if __name__ == "__main__":
    raise SystemExit(main())
