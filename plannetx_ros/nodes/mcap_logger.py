"""The ``mcap_logger`` node (``/plannetx/mcap_logger``): records topics from ``raw=True``
subscriptions (the exact CDR wire bytes, as rosbag2 does) into the rosbag2 layout
(:class:`plannetx_ros.offline.bagfile.BagWriter`: ``metadata.yaml`` + MCAP files written by the ``mcap``
package's writer, ``ros2`` profile, zstd chunks with CRCs, split by ``max_bag_size`` /
``max_bag_duration_s``).

Every received message is written at once; a topic's channel is created with its first message, so
``offered_qos_profiles`` holds the QoS its publishers offer. The open chunk is flushed to the
operating system every ``flush_period_s``, so a SIGKILL loses at most that last chunk
(``plannetx-ros bag-reindex`` recovers the rest). SIGINT/SIGTERM stop the spin; the logger then keeps
taking messages until no recorded topic delivered one for ``drain_s`` (at most ``drain_max_s``) and
closes the bag. ``metadata.yaml`` ``custom_data`` records the provenance read from ``planner/status``
(backend, checkpoint hash, OcpConfig hash of every backend that planned). ``mcap_logger/status``
(latched) reports counts every ``status_period_s``, whenever the set of topics with a matched
publisher changes, and at most every 0.05 s while counts change (the player waits on it for its
final messages). Topics of unknown type are subscribed once the graph shows their type.
"""
from __future__ import annotations

import dataclasses
import datetime
import signal
import threading
import time
from pathlib import Path
from typing import Any, Optional

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rclpy.signals import SignalHandlerOptions

import msg_adapters as ma
from msg_adapters.topics import (
    DEFAULT_LOG_TOPICS,
    LOGGER_NODE,
    LOGGER_STATUS,
    NAMESPACE,
    PLANNER_STATUS_TOPIC,
    TOPIC_TYPES,
    logger_status_qos,
    message_class,
)
from plannetx_ros.offline.bagfile import INTERFACE_QOS, BagWriter
from plannetx_ros.offline.provenance import PROVENANCE_KEYS, custom_data_from

from ._common import descriptor

DEFAULT_TOPICS = DEFAULT_LOG_TOPICS
COMPRESSIONS = ("zstd", "lz4", "none")


@dataclasses.dataclass(frozen=True)
class LoggerConfig:
    """output: bag folder (must not exist; '' = ``bags/plannetx_<UTC time>``); topics: names (relative ones
    are in the node namespace); qos_depth: subscription queue; reliability 'reliable'/'best_effort';
    status_period_s: 0 = no periodic status; drain_s [s]: after a stop signal, close once no message
    came for this long; drain_max_s [s]: close after this at the latest; max_bag_size [bytes] /
    max_bag_duration_s [s]: split into a new MCAP file (0 = never); flush_period_s [s]: hand the open
    chunk to the OS this often (what a SIGKILL can lose); chunk_size [bytes]; compression: zstd, lz4, none."""

    output: str = ""
    topics: tuple[str, ...] = DEFAULT_TOPICS
    qos_depth: int = 1000
    reliability: str = "reliable"
    status_period_s: float = 1.0
    drain_s: float = 0.2
    drain_max_s: float = 5.0
    max_bag_size: int = 0
    max_bag_duration_s: float = 0.0
    flush_period_s: float = 1.0
    chunk_size: int = 256 * 1024
    compression: str = "zstd"

    def __post_init__(self) -> None:
        object.__setattr__(self, "topics", tuple(self.topics))
        if not self.topics or any(not isinstance(t, str) or not t.strip("/") for t in self.topics):
            raise ValueError(f"topics: must be a non-empty list of topic names, got {list(self.topics)}")
        if len(set(self.topics)) != len(self.topics):
            raise ValueError(f"topics: duplicates in {list(self.topics)}")
        for name, lo, hi in (("qos_depth", 1, 100000), ("max_bag_size", 0, 1 << 50), ("chunk_size", 1024, 1 << 30)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
                raise ValueError(f"{name}: must be an int in [{lo}, {hi}], got {v!r}")
        if self.reliability not in ("reliable", "best_effort"):
            raise ValueError(f"reliability: {self.reliability!r} is not one of ('reliable', 'best_effort')")
        if self.compression not in COMPRESSIONS:
            raise ValueError(f"compression: {self.compression!r} is not one of {COMPRESSIONS}")
        for name, lo, hi in (("status_period_s", 0.0, 3600.0), ("drain_s", 0.0, 60.0), ("drain_max_s", 0.0, 600.0),
                             ("max_bag_duration_s", 0.0, 1e9), ("flush_period_s", 0.01, 3600.0)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not lo <= v <= hi:
                raise ValueError(f"{name}: must be a number in [{lo}, {hi}], got {v!r}")
        if self.output and Path(self.output).exists():
            raise ValueError(f"output: {self.output} already exists (a bag folder must be new)")

    def output_path(self) -> Path:
        if self.output:
            return Path(self.output)
        return Path("bags") / datetime.datetime.now(datetime.timezone.utc).strftime("plannetx_%Y%m%d_%H%M%S_%f")


def _duration(d: Any) -> dict[str, int]:
    ns = int(d.nanoseconds)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def qos_to_dict(q: Any) -> dict[str, Any]:
    """An rclpy QoSProfile as rosbag2 writes an offered QoS profile (metadata version 9)."""
    def name(policy: Any) -> str:
        return policy.name.lower()

    return {"history": name(q.history), "depth": int(q.depth), "reliability": name(q.reliability),
            "durability": name(q.durability), "deadline": _duration(q.deadline), "lifespan": _duration(q.lifespan),
            "liveliness": name(q.liveliness), "liveliness_lease_duration": _duration(q.liveliness_lease_duration),
            "avoid_ros_namespace_conventions": bool(q.avoid_ros_namespace_conventions)}


class McapLoggerNode(Node):
    """Raw subscriptions -> :class:`BagWriter` (rosbag2 v9 layout, mcap writer)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(LOGGER_NODE, namespace=kwargs.pop("namespace", NAMESPACE), **kwargs)
        ro = dict(read_only=True)
        d = self.declare_parameter
        d("output", "", descriptor("bag folder to create ('' = bags/plannetx_<UTC time>)", **ro))
        d("topics", list(DEFAULT_TOPICS), descriptor("topics to record (relative = in the node namespace)", **ro))
        d("qos_depth", 1000, descriptor("subscription queue depth", int_range=(1, 100000), **ro))
        d("reliability", "reliable", descriptor("subscription reliability", constraints="reliable or best_effort",
                                                **ro))
        d("status_period_s", 1.0, descriptor("period of mcap_logger/status (0 = off)", float_range=(0.0, 3600.0), **ro))
        d("drain_s", 0.2, descriptor("after a stop signal, close once no message came for this long",
                                     float_range=(0.0, 60.0), **ro))
        d("drain_max_s", 5.0, descriptor("after a stop signal, close after this at the latest",
                                         float_range=(0.0, 600.0), **ro))
        d("max_bag_size", 0, descriptor("bytes per MCAP file before a split (0 = no split)",
                                        int_range=(0, 1 << 50), **ro))
        d("max_bag_duration_s", 0.0, descriptor("seconds per MCAP file before a split (0 = no split)",
                                                float_range=(0.0, 1e9), **ro))
        d("flush_period_s", 1.0, descriptor("hand the open chunk to the OS this often (a SIGKILL loses at most this)",
                                            float_range=(0.01, 3600.0), **ro))
        d("chunk_size", 256 * 1024, descriptor("uncompressed MCAP chunk size, bytes", int_range=(1024, 1 << 30), **ro))
        d("compression", "zstd", descriptor("chunk compression", constraints=f"one of: {', '.join(COMPRESSIONS)}",
                                            **ro))
        names = [f.name for f in dataclasses.fields(LoggerConfig)]
        self.config = LoggerConfig(**{n: self.get_parameter(n).value for n in names})
        self.path = self.config.output_path()
        self._writer = BagWriter(self.path, max_bag_size=self.config.max_bag_size,
                                 max_bag_duration_s=self.config.max_bag_duration_s, chunk_size=self.config.chunk_size,
                                 compression=self.config.compression)
        self._lock = threading.Lock()
        self._closed = False
        self.counts: dict[str, int] = {}
        self.bytes = 0
        self.last_message_s = time.monotonic()
        self._types: dict[str, str] = {}
        self._subs: dict[str, Any] = {}
        self._provenance: dict[str, dict[str, str]] = {}
        self._dirty = False  # written since the last flush
        self.flushed = 0     # messages on disk at the last flush (all of them survive a SIGKILL)
        self._status_total = -1
        self._qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=self.config.qos_depth,
                               durability=DurabilityPolicy.VOLATILE,
                               reliability=ReliabilityPolicy.RELIABLE if self.config.reliability == "reliable"
                               else ReliabilityPolicy.BEST_EFFORT)
        self._unresolved: list[str] = []
        for topic in self.config.topics:
            full = self.resolve_topic_name(topic)
            if full in TOPIC_TYPES:
                self._subscribe(full, TOPIC_TYPES[full])
            else:
                self._unresolved.append(full)
        self._discover_timer = self.create_timer(0.5, self._discover) if self._unresolved else None
        # Latched (transient local), so a late subscriber (the player waiting for the recording) gets it.
        self.pub_status = self.create_publisher(DiagnosticArray, LOGGER_STATUS, logger_status_qos())
        self._connected: tuple[str, ...] = ()
        self._conn_timer = self.create_timer(0.05, self._check_connected)
        self._flush_timer = self.create_timer(self.config.flush_period_s, self.flush)
        if self.config.status_period_s > 0:
            self.create_timer(self.config.status_period_s, self.publish_status)
        self.get_logger().info(f"recording {len(self.config.topics)} topic(s) to {self.path}")

    def _subscribe(self, topic: str, type_name: str) -> None:
        self._types[topic] = type_name
        self.counts[topic] = 0
        provenance = topic == PLANNER_STATUS_TOPIC

        def write(raw: bytes, topic: str = topic) -> None:
            t = time.time_ns()
            with self._lock:
                if self._closed:
                    return
                if topic not in self._writer.topics:
                    self._writer.add_topic(topic, self._types[topic], self._offered_qos(topic))
                self._writer.write(topic, t, raw)
                self.counts[topic] += 1
                self.bytes += len(raw)
                self._dirty = True
            self.last_message_s = time.monotonic()
            if provenance:
                self._read_provenance(raw)

        self._subs[topic] = self.create_subscription(message_class(type_name), topic, write, self._qos, raw=True)

    def _offered_qos(self, topic: str) -> list[dict[str, Any]]:
        """The QoS profiles the topic's publishers offer (the interface QoS when none is visible)."""
        try:
            infos = self.get_publishers_info_by_topic(topic)
        except Exception:  # noqa: BLE001 - the graph query is best effort
            infos = []
        profiles = [qos_to_dict(i.qos_profile) for i in infos]
        return profiles or [dict(INTERFACE_QOS)]

    def _read_provenance(self, raw: bytes) -> None:
        """Backend, checkpoint hash and OcpConfig hash of planner statuses -> metadata custom_data."""
        try:
            values, _ = ma.msg_to_status(deserialize_message(raw, DiagnosticArray))
        except Exception:  # noqa: BLE001 - a foreign status is recorded, just not read
            return
        backend = values.get("backend")
        if not backend or backend in self._provenance or values.get("event") != "plan":
            return
        self._provenance[backend] = {k: values[k] for k in PROVENANCE_KEYS if k in values}
        with self._lock:
            for k, v in custom_data_from(self._provenance).items():
                self._writer.set_custom_data(k, v)

    def _check_connected(self) -> None:
        """Publish the status when the set of topics with a matched publisher changes, or counts changed."""
        connected = tuple(t for t, sub in self._subs.items() if sub.get_publisher_count() > 0)
        if connected != self._connected or self.total() != self._status_total:
            self._connected = connected
            self.publish_status()

    def _discover(self) -> None:
        known = dict(self.get_topic_names_and_types())
        for topic in list(self._unresolved):
            types = known.get(topic)
            if types:
                self._unresolved.remove(topic)
                try:
                    self._subscribe(topic, types[0])
                    self.get_logger().info(f"recording {topic} [{types[0]}]")
                except Exception as exc:  # noqa: BLE001 - an unknown type must not stop the recording
                    self.get_logger().error(f"cannot record {topic} [{types[0]}]: {exc}")
        if not self._unresolved and self._discover_timer is not None:
            self._discover_timer.cancel()

    def total(self) -> int:
        return sum(self.counts.values())

    def flush(self) -> None:
        """Hand the open chunk to the operating system (if anything was written since the last flush)."""
        with self._lock:
            if self._dirty and not self._closed:
                self._writer.flush()
                self._dirty = False
                self.flushed = self._writer.message_count

    def publish_status(self) -> None:
        total = self.total()
        self._status_total = total
        values = {"output": str(self.path), "received": total, "bytes": self.bytes,
                  "topics": len(self.config.topics), "connected": len(self._connected),
                  ma.LOGGER_CONNECTED_KEY: ",".join(self._connected), "files": len(self._writer.files),
                  "flushed": self.flushed}
        values.update({f"{ma.LOGGER_COUNT_PREFIX}{k}": v for k, v in self.counts.items()})
        self.pub_status.publish(ma.diagnostic_msg(ma.LOGGER_STATUS_NAME, self.get_clock().now().nanoseconds, 0,
                                                  f"{total} messages", values))

    def close(self) -> None:
        """Close the bag (idempotent): every subscribed topic listed, MCAP summary, metadata.yaml."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            for topic, typ in self._types.items():
                if topic not in self._writer.topics:
                    self._writer.add_topic(topic, typ, self._offered_qos(topic))
            self._writer.close()
        self.get_logger().info(f"closed bag {self.path}: {self.total()} messages "
                               + ", ".join(f"{k}={v}" for k, v in self.counts.items()))


def drain(executor: Any, node: McapLoggerNode) -> None:
    """Spin until no message came for ``drain_s`` (at most ``drain_max_s``): what is queued gets recorded."""
    end = time.monotonic() + node.config.drain_max_s
    node.last_message_s = time.monotonic()
    while rclpy.ok() and time.monotonic() < end and time.monotonic() - node.last_message_s < node.config.drain_s:
        executor.spin_once(timeout_sec=0.02)


def main(args: Optional[list[str]] = None) -> int:
    """Console script ``mcap_logger``. SIGINT/SIGTERM: drain until quiet, close the bag, exit 0."""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    node: Optional[McapLoggerNode] = None
    rc = 0
    try:
        node = McapLoggerNode()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while rclpy.ok() and not stop.is_set():
            executor.spin_once(timeout_sec=0.1)
        drain(executor, node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ValueError as exc:
        rclpy.logging.get_logger("mcap_logger").fatal(f"invalid configuration: {exc}")
        rc = 2
    finally:
        if node is not None:
            node.close()
            node.destroy_node()
        rclpy.try_shutdown()
    return rc


if __name__ == "__main__":
    raise SystemExit(main())
