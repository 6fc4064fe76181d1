"""The ``mcap_logger`` node (``/plannetx/mcap_logger``): records topics from ``raw=True``
subscriptions (the exact CDR wire bytes, as rosbag2 does) into the rosbag2 layout (a bag folder with
``metadata.yaml`` and an MCAP file, rosbags' writer, ``ros2`` profile).

Every received message is written at once (the writer is far faster than DDS delivery), so nothing
received is lost; SIGINT/SIGTERM stop the spin, the queue is drained for ``drain_s`` and the bag is
closed cleanly (also on node shutdown). ``mcap_logger/status`` reports counts every
``status_period_s`` and whenever the set of topics with a matched publisher changes (latched, so
the player can wait until the recording is connected). Topics of unknown type are subscribed once the graph shows their type.
"""
from __future__ import annotations

import dataclasses
import datetime
import importlib
import signal
import threading
import time
from pathlib import Path
from typing import Any, Optional

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

import msg_adapters as ma

from msg_adapters.topics import DEFAULT_LOG_TOPICS, LOGGER_NODE, LOGGER_STATUS, NAMESPACE, TOPIC_TYPES, logger_status_qos

from ._common import descriptor

DEFAULT_TOPICS = DEFAULT_LOG_TOPICS


@dataclasses.dataclass(frozen=True)
class LoggerConfig:
    """output: bag folder (must not exist; '' = ``bags/plannetx_<UTC time>``); topics: names (relative ones
    are in the node namespace); qos_depth: subscription queue; reliability 'reliable'/'best_effort';
    status_period_s: 0 = no status; drain_s [s]: spin on after a stop signal to take queued messages."""

    output: str = ""
    topics: tuple[str, ...] = DEFAULT_TOPICS
    qos_depth: int = 1000
    reliability: str = "reliable"
    status_period_s: float = 1.0
    drain_s: float = 0.2

    def __post_init__(self) -> None:
        object.__setattr__(self, "topics", tuple(self.topics))
        if not self.topics or any(not isinstance(t, str) or not t.strip("/") for t in self.topics):
            raise ValueError(f"topics: must be a non-empty list of topic names, got {list(self.topics)}")
        if len(set(self.topics)) != len(self.topics):
            raise ValueError(f"topics: duplicates in {list(self.topics)}")
        if isinstance(self.qos_depth, bool) or not isinstance(self.qos_depth, int) or not 1 <= self.qos_depth <= 100000:
            raise ValueError(f"qos_depth: must be an int in [1, 100000], got {self.qos_depth!r}")
        if self.reliability not in ("reliable", "best_effort"):
            raise ValueError(f"reliability: {self.reliability!r} is not one of ('reliable', 'best_effort')")
        for name, hi in (("status_period_s", 3600.0), ("drain_s", 60.0)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0.0 <= v <= hi:
                raise ValueError(f"{name}: must be a number in [0, {hi}], got {v!r}")
        if self.output and Path(self.output).exists():
            raise ValueError(f"output: {self.output} already exists (a bag folder must be new)")

    def output_path(self) -> Path:
        if self.output:
            return Path(self.output)
        return Path("bags") / datetime.datetime.now(datetime.timezone.utc).strftime("plannetx_%Y%m%d_%H%M%S_%f")


def _msg_class(type_name: str) -> Any:
    pkg, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


class McapLoggerNode(Node):
    """Raw subscriptions -> rosbags ``Writer`` (rosbag2 v9, MCAP storage)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(LOGGER_NODE, namespace=kwargs.pop("namespace", NAMESPACE), **kwargs)
        ro = dict(read_only=True)
        d = self.declare_parameter
        d("output", "", descriptor("bag folder to create ('' = bags/plannetx_<UTC time>)", **ro))
        d("topics", list(DEFAULT_TOPICS), descriptor("topics to record (relative = in the node namespace)", **ro))
        d("qos_depth", 1000, descriptor("subscription queue depth", int_range=(1, 100000), **ro))
        d("reliability", "reliable", descriptor("subscription reliability", constraints="reliable or best_effort", **ro))
        d("status_period_s", 1.0, descriptor("period of mcap_logger/status (0 = off)", float_range=(0.0, 3600.0), **ro))
        d("drain_s", 0.2, descriptor("spin on after a stop signal to take queued messages", float_range=(0.0, 60.0), **ro))
        names = [f.name for f in dataclasses.fields(LoggerConfig)]
        self.config = LoggerConfig(**{n: self.get_parameter(n).value for n in names})
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import Stores, get_typestore

        self._typestore = get_typestore(Stores.ROS2_JAZZY)
        self.path = self.config.output_path()
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        self._lock = threading.Lock()
        self._closed = False
        self.counts: dict[str, int] = {}
        self.bytes = 0
        self._conns: dict[str, Any] = {}
        self._subs: dict[str, Any] = {}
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
        if self.config.status_period_s > 0:
            self.create_timer(self.config.status_period_s, self.publish_status)
        self.get_logger().info(f"recording {len(self.config.topics)} topic(s) to {self.path}")

    def _subscribe(self, topic: str, type_name: str) -> None:
        conn = self._writer.add_connection(topic, type_name, typestore=self._typestore)
        self._conns[topic] = conn
        self.counts[topic] = 0

        def write(raw: bytes, topic: str = topic, conn: Any = conn) -> None:
            t = time.time_ns()
            with self._lock:
                if self._closed:
                    return
                self._writer.write(conn, t, raw)
                self.counts[topic] += 1
                self.bytes += len(raw)

        self._subs[topic] = self.create_subscription(_msg_class(type_name), topic, write, self._qos, raw=True)

    def _check_connected(self) -> None:
        """Publish the status as soon as the set of topics with a matched publisher changes."""
        connected = tuple(t for t, sub in self._subs.items() if sub.get_publisher_count() > 0)
        if connected != self._connected:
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

    def publish_status(self) -> None:
        values = {"output": str(self.path), "received": self.total(), "bytes": self.bytes,
                  "topics": len(self.config.topics), "connected": len(self._connected),
                  "connected_topics": ",".join(self._connected)}
        values.update({f"count:{k}": v for k, v in self.counts.items()})
        self.pub_status.publish(ma.diagnostic_msg(ma.LOGGER_STATUS_NAME, self.get_clock().now().nanoseconds, 0,
                                                  f"{self.total()} messages", values))

    def close(self) -> None:
        """Close the bag (idempotent): writes the MCAP summary and metadata.yaml."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._writer.close()
        self.get_logger().info(f"closed bag {self.path}: {self.total()} messages "
                               + ", ".join(f"{k}={v}" for k, v in self.counts.items()))


def main(args: Optional[list[str]] = None) -> int:
    """Console script ``mcap_logger``. SIGINT/SIGTERM: drain, close the bag, exit 0."""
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
        end = time.monotonic() + node.config.drain_s
        while rclpy.ok() and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.02)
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
