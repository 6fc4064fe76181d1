"""The rosbag2 bag layout on disk, written with the ``mcap`` package's writer (no ROS needed).

A bag is a folder ``NAME/`` holding ``metadata.yaml`` (rosbag2 version 9) and one or more MCAP files
``NAME_0.mcap, NAME_1.mcap, ...`` (split by size and duration as rosbag2's ``max_bag_size`` /
``max_bag_duration`` do). Each MCAP file has the ``ros2`` profile, ``ros2msg`` schemas (the full message
definition with its dependencies, as rosbag2 stores them), ``cdr`` channels whose metadata carries
``offered_qos_profiles`` and ``topic_type_hash``, zstd-compressed chunks with CRCs, a data-section
CRC, and the ``rosbag2`` metadata record. A marker file ``.plannetx_bag`` says the folder was
written by this package (``--overwrite`` replaces only such folders).

Crash safety: every byte the writer emits goes straight to the operating system (no user-space
buffer), and :meth:`BagWriter.flush` closes the open chunk; a writer flushed every second loses at
most the last chunk to a SIGKILL. :func:`reindex` (``plannetx-ros bag-reindex``) rebuilds a readable
file and ``metadata.yaml`` from what is on disk. :func:`check_bag` says in one line what is wrong
with a path that is not a readable bag.
"""
from __future__ import annotations

import dataclasses
import logging
import os
import shutil
from pathlib import Path
from typing import Any, BinaryIO, Mapping, Optional, Sequence

import yaml

log = logging.getLogger(__name__)

MARKER = ".plannetx_bag"
METADATA = "metadata.yaml"
ROSBAG2_VERSION = 9
# rosbag2's "infinite" duration in metadata (RMW_DURATION_INFINITE split into sec / nsec)
_INFINITE = {"sec": 9223372036, "nsec": 854775807}


def qos_dict(reliability: str = "reliable", durability: str = "volatile", history: str = "keep_last",
             depth: int = 10) -> dict[str, Any]:
    """One offered QoS profile as rosbag2 (metadata version 9) writes it."""
    return {"history": history, "depth": int(depth), "reliability": reliability, "durability": durability,
            "deadline": dict(_INFINITE), "lifespan": dict(_INFINITE), "liveliness": "automatic",
            "liveliness_lease_duration": dict(_INFINITE), "avoid_ros_namespace_conventions": False}


INTERFACE_QOS = qos_dict()  # what every interface topic offers (msg_adapters.topics.interface_qos)


class _Typestore:
    """Message definitions and RIHS01 type hashes from rosbags' Jazzy typestore (cached)."""

    _ts: Any = None
    _cache: dict[str, tuple[str, str]] = {}

    @classmethod
    def get(cls, msgtype: str) -> tuple[str, str]:
        if msgtype not in cls._cache:
            if cls._ts is None:
                from rosbags.typesys import Stores, get_typestore

                cls._ts = get_typestore(Stores.ROS2_JAZZY)
            try:
                msgdef, _ = cls._ts.generate_msgdef(msgtype, ros_version=2)
                rihs = cls._ts.hash_rihs01(msgtype)
            except Exception as exc:  # noqa: BLE001 - an unknown type is the caller's input error
                raise ValueError(f"message type {msgtype!r} is not known to rosbags' Jazzy typestore ({exc})") from None
            cls._cache[msgtype] = (msgdef, rihs)
        return cls._cache[msgtype]


class _Unbuffered:
    """A binary file whose every write reaches the operating system at once (survives SIGKILL)."""

    def __init__(self, path: Path) -> None:
        self._f: BinaryIO = open(path, "xb", buffering=0)

    def write(self, data: bytes) -> int:
        view = memoryview(data)
        while view:
            n = self._f.write(view)
            view = view[n:]
        return len(data)

    def tell(self) -> int:
        return self._f.tell()

    def flush(self) -> None:
        pass

    def close(self) -> None:
        self._f.close()


@dataclasses.dataclass
class _Topic:
    name: str
    msgtype: str
    qos: list[dict[str, Any]]
    count: int = 0


@dataclasses.dataclass
class _File:
    path: Path
    start_ns: Optional[int] = None
    end_ns: int = 0
    count: int = 0


class BagWriter:
    """Writes a new bag folder ``path`` (refused if it exists).

    max_bag_size [bytes] / max_bag_duration_s [s]: start a new MCAP file once the current one is this
    large / spans this long (0 = never), like rosbag2; chunk_size [bytes]: uncompressed chunk size;
    custom_data: ``metadata.yaml`` custom_data (str -> str, updatable with :meth:`set_custom_data`).
    """

    def __init__(self, path: str | Path, *, max_bag_size: int = 0, max_bag_duration_s: float = 0.0,
                 chunk_size: int = 256 * 1024, compression: str = "zstd",
                 custom_data: Optional[Mapping[str, str]] = None) -> None:
        from mcap.writer import CompressionType

        if compression not in ("zstd", "lz4", "none"):
            raise ValueError(f"compression: {compression!r} is not one of ('zstd', 'lz4', 'none')")
        if max_bag_size < 0 or max_bag_duration_s < 0:
            raise ValueError("max_bag_size and max_bag_duration_s must be >= 0 (0 = no split)")
        self.path = Path(path)
        if self.path.exists():
            raise ValueError(f"bag folder {self.path} already exists (a bag folder must be new)")
        self.path.mkdir(parents=True)
        (self.path / MARKER).write_text("written by plannetx_ros\n")
        self.max_bag_size = int(max_bag_size)
        self.max_bag_duration_ns = int(round(max_bag_duration_s * 1e9))
        self.chunk_size = int(chunk_size)
        self._compression = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                             "none": CompressionType.NONE}[compression]
        self.custom_data: dict[str, str] = dict(custom_data or {})
        self.topics: dict[str, _Topic] = {}
        self.files: list[_File] = []
        self._writer: Any = None
        self._stream: Optional[_Unbuffered] = None
        self._channels: dict[str, int] = {}
        self._schemas: dict[str, int] = {}
        self._seq: dict[str, int] = {}
        self.closed = False
        self._open_file()

    # ------------------------------------------------------------------ files
    def _open_file(self) -> None:
        from mcap.writer import Writer

        f = _File(self.path / f"{self.path.name}_{len(self.files)}.mcap")
        self.files.append(f)
        self._stream = _Unbuffered(f.path)
        self._writer = Writer(self._stream, chunk_size=self.chunk_size, compression=self._compression,
                              enable_crcs=True, enable_data_crcs=True)
        self._writer.start(profile="ros2", library="plannetx_ros (mcap python)")
        self._channels.clear()
        self._schemas.clear()
        self._last_tell, self._open_bytes = self._stream.tell(), 0
        for t in self.topics.values():
            self._register(t)

    def _register(self, t: _Topic) -> None:
        msgdef, rihs = _Typestore.get(t.msgtype)
        if t.msgtype not in self._schemas:
            self._schemas[t.msgtype] = self._writer.register_schema(t.msgtype, "ros2msg", msgdef.encode())
        self._channels[t.name] = self._writer.register_channel(
            t.name, "cdr", self._schemas[t.msgtype],
            {"offered_qos_profiles": yaml.safe_dump(t.qos, sort_keys=False), "topic_type_hash": rihs})

    def _finish_file(self) -> None:
        self._writer.add_metadata("rosbag2", {"serialized_metadata": yaml.safe_dump(
            self.metadata()["rosbag2_bagfile_information"], sort_keys=False)})
        self._writer.finish()
        self._stream.close()

    # ------------------------------------------------------------------ writing
    def add_topic(self, topic: str, msgtype: str, qos: Optional[Sequence[Mapping[str, Any]]] = None) -> None:
        """Declare ``topic`` of ``msgtype`` ("pkg/msg/Type") with its offered QoS profiles (rosbag2 dicts)."""
        if topic in self.topics:
            if self.topics[topic].msgtype != msgtype:
                raise ValueError(f"topic {topic}: type {msgtype} differs from {self.topics[topic].msgtype}")
            return
        t = _Topic(topic, msgtype, [dict(q) for q in (qos or [INTERFACE_QOS])])
        self.topics[topic] = t
        self._seq[topic] = 0
        self._register(t)

    def write(self, topic: str, log_time_ns: int, data: bytes, publish_time_ns: Optional[int] = None) -> None:
        """Append one CDR message (bytes exactly as on the wire) received at ``log_time_ns``."""
        if self.closed:
            raise ValueError(f"bag {self.path} is closed")
        if topic not in self.topics:
            raise ValueError(f"topic {topic} was not added (add_topic first)")
        f = self.files[-1]
        tell = self._stream.tell()
        if tell != self._last_tell:  # a chunk went to disk: the open chunk starts empty again
            self._last_tell, self._open_bytes = tell, 0
        if f.count and ((self.max_bag_size and tell + self._open_bytes >= self.max_bag_size)
                        or (self.max_bag_duration_ns and log_time_ns - f.start_ns >= self.max_bag_duration_ns)):
            self._finish_file()
            self._open_file()
            f = self.files[-1]
        self._seq[topic] += 1
        self._writer.add_message(self._channels[topic], int(log_time_ns), bytes(data),
                                 int(log_time_ns if publish_time_ns is None else publish_time_ns), self._seq[topic])
        f.start_ns = log_time_ns if f.start_ns is None else min(f.start_ns, log_time_ns)
        f.end_ns = max(f.end_ns, log_time_ns)
        f.count += 1
        self._open_bytes += len(data) + 31  # message record overhead: opcode, length, header fields
        self.topics[topic].count += 1

    def flush(self) -> None:
        """Close the open chunk and hand it to the operating system (a SIGKILL after this loses nothing)."""
        if not self.closed:
            self._writer.flush()

    def set_custom_data(self, key: str, value: str) -> None:
        self.custom_data[str(key)] = str(value)

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self.topics.values())

    def metadata(self) -> dict[str, Any]:
        """The ``metadata.yaml`` content (rosbag2 version 9) for what has been written so far."""
        return build_metadata([(f.path.name, f.start_ns, f.end_ns, f.count) for f in self.files],
                              [(t.name, t.msgtype, t.qos, t.count) for t in self.topics.values()], self.custom_data)

    def close(self) -> None:
        """Finish the MCAP file (summary, indexes, footer) and write ``metadata.yaml`` (idempotent)."""
        if self.closed:
            return
        self._finish_file()
        self.closed = True
        write_metadata(self.path, self.metadata())

    def __enter__(self) -> "BagWriter":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def build_metadata(files: Sequence[tuple[str, Optional[int], int, int]],
                   topics: Sequence[tuple[str, str, list, int]], custom_data: Mapping[str, str]) -> dict[str, Any]:
    """rosbag2 version-9 metadata from per-file (name, start ns, end ns, count) and per-topic
    (name, type, offered QoS list, count)."""
    starts = [s for _, s, _, c in files if c and s is not None]
    start = min(starts) if starts else 0
    end = max((e for _, _, e, c in files if c), default=0)
    return {"rosbag2_bagfile_information": {
        "version": ROSBAG2_VERSION,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": max(0, end - start)},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": sum(c for *_, c in files),
        "topics_with_message_count": [
            {"topic_metadata": {"name": name, "type": typ, "serialization_format": "cdr",
                                "offered_qos_profiles": list(qos), "type_description_hash": _Typestore.get(typ)[1]},
             "message_count": count} for name, typ, qos, count in topics],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [name for name, *_ in files],
        "files": [{"path": name, "starting_time": {"nanoseconds_since_epoch": s if c and s is not None else 0},
                   "duration": {"nanoseconds": max(0, e - s) if c and s is not None else 0}, "message_count": c}
                  for name, s, e, c in files],
        "custom_data": dict(custom_data) or None,
        "ros_distro": "jazzy",
    }}


def write_metadata(folder: Path, metadata: Mapping[str, Any]) -> None:
    """Write ``metadata.yaml`` atomically (a temporary file renamed over it)."""
    tmp = folder / (METADATA + ".tmp")
    tmp.write_text(yaml.safe_dump(dict(metadata), sort_keys=False))
    os.replace(tmp, folder / METADATA)


# ---------------------------------------------------------------------------------------- reading raw
@dataclasses.dataclass
class Recovered:
    """What a possibly truncated MCAP file holds: schemas {id: (name, encoding, data)}, channels
    {id: (topic, schema id, encoding, metadata)}, messages [(channel id, log ns, publish ns, seq, data)];
    complete: the file has its footer; problem: why reading stopped early ('' if it did not);
    bad_chunks: chunks dropped because their CRC did not match."""

    schemas: dict[int, tuple[str, str, bytes]]
    channels: dict[int, tuple[str, int, str, dict[str, str]]]
    messages: list[tuple[int, int, int, int, bytes]]
    complete: bool
    problem: str
    bad_chunks: int


def recover(path: Path) -> Recovered:
    """Read every complete record of an MCAP file from the start (no summary needed); stop at the first
    truncated or malformed record. Chunks whose CRC does not match are dropped (counted)."""
    from mcap.records import Channel, Chunk, Footer, Message, Schema
    from mcap.stream_reader import StreamReader, breakup_chunk

    schemas: dict[int, tuple[str, str, bytes]] = {}
    channels: dict[int, tuple[str, int, str, dict[str, str]]] = {}
    messages: list[tuple[int, int, int, int, bytes]] = []
    complete, problem, bad = False, "", 0

    def take(rec: Any) -> None:
        if isinstance(rec, Schema):
            schemas[rec.id] = (rec.name, rec.encoding, bytes(rec.data))
        elif isinstance(rec, Channel):
            channels[rec.id] = (rec.topic, rec.schema_id, rec.message_encoding, dict(rec.metadata))
        elif isinstance(rec, Message):
            messages.append((rec.channel_id, rec.log_time, rec.publish_time, rec.sequence, bytes(rec.data)))

    with open(path, "rb") as fh:
        reader = StreamReader(fh, emit_chunks=True, record_size_limit=1 << 30)
        try:
            for rec in reader.records:
                if isinstance(rec, Chunk):
                    try:
                        inner = breakup_chunk(rec, validate_crc=True)
                    except Exception:  # noqa: BLE001 - a damaged chunk is dropped, the rest is kept
                        bad += 1
                        continue
                    for r in inner:
                        take(r)
                elif isinstance(rec, Footer):
                    complete = True
                else:
                    take(rec)
        except Exception as exc:  # noqa: BLE001 - truncation shows as any of several errors
            problem = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
    if not complete and not problem:
        problem = "no footer (the file ends early)"
    return Recovered(schemas, channels, messages, complete, problem, bad)


def validate_mcap(path: Path) -> int:
    """Read ``path`` with mcap's stream reader validating every chunk CRC and the data-section CRC;
    returns the message count; ValueError naming the problem otherwise."""
    from mcap.records import Message
    from mcap.stream_reader import StreamReader

    n = 0
    try:
        with open(path, "rb") as fh:
            for rec in StreamReader(fh, validate_crcs=True).records:
                n += isinstance(rec, Message)
    except Exception as exc:  # noqa: BLE001
        raise ValueError(f"{path}: {type(exc).__name__}: {exc}") from None
    return n


def mcap_files(path: Path) -> list[Path]:
    """The MCAP files of a bag folder in split order (``NAME_0.mcap``, ``NAME_1.mcap``, ...)."""
    def key(p: Path) -> tuple[int, str]:
        tail = p.stem.rsplit("_", 1)[-1]
        return (int(tail) if tail.isdigit() else 1 << 30, p.name)

    return sorted((p for p in path.glob("*.mcap") if p.is_file()), key=key)


_CHECKED: dict[tuple, Path] = {}


def _state(path: Path) -> tuple:
    """What a check depends on: the path and the size and mtime of each of its files."""
    files = [path] if path.is_file() else sorted(p for p in path.iterdir() if p.is_file())
    return (str(path.resolve()),) + tuple((p.name, p.stat().st_size, p.stat().st_mtime_ns) for p in files)


def check_bag(path: str | Path) -> Path:
    """``path`` if it is a readable bag (a rosbag2 folder with metadata.yaml, or a bare complete .mcap
    file); else ValueError saying in one line what is wrong and what to do. Every MCAP file is read
    through once (chunk CRCs checked); the verdict is cached until a file of the bag changes."""
    path = Path(path)
    if path.exists():
        key = _state(path)
        if key in _CHECKED:
            return path
        _check_bag(path)
        _CHECKED[key] = path
        return path
    return _check_bag(path)


def _check_bag(path: Path) -> Path:
    if not path.exists():
        raise ValueError(f"{path} does not exist")
    if path.is_file():
        if path.suffix != ".mcap":
            raise ValueError(f"{path} is not a bag (expected a bag folder or a .mcap file)")
        rec = recover(path)
        if not rec.complete:
            raise ValueError(f"{path} is damaged or incomplete ({rec.problem}); "
                             f"`plannetx-ros bag-reindex {path.parent}` recovers {len(rec.messages)} messages")
        return path
    files = mcap_files(path)
    if not (path / METADATA).exists():
        if not files:
            raise ValueError(f"{path} is not a bag folder (no metadata.yaml and no .mcap file)")
        raise ValueError(f"{path} has no metadata.yaml (the recording did not close: killed?); "
                         f"`plannetx-ros bag-reindex {path}` rebuilds it")
    try:
        meta = yaml.safe_load((path / METADATA).read_text())["rosbag2_bagfile_information"]
        names = list(meta["relative_file_paths"])
    except Exception:  # noqa: BLE001
        raise ValueError(f"{path / METADATA} is not rosbag2 metadata; "
                         f"`plannetx-ros bag-reindex {path}` rebuilds it") from None
    for name in names:
        f = path / name
        if not f.exists():
            raise ValueError(f"{path}: {name} listed in metadata.yaml is missing")
        if f.suffix == ".mcap":
            rec = recover(f)
            if not rec.complete or rec.bad_chunks:
                raise ValueError(f"{f} is damaged or incomplete ({rec.problem or f'{rec.bad_chunks} bad chunk(s)'}); "
                                 f"`plannetx-ros bag-reindex {path}` rebuilds a readable bag")
    return path


# ---------------------------------------------------------------------------------------- reindex
@dataclasses.dataclass(frozen=True)
class ReindexReport:
    """Per file: (name, messages kept, what was wrong or ''); moved: damaged originals kept under a new name."""

    path: str
    files: list[tuple[str, int, str]]
    moved: list[str]

    @property
    def messages(self) -> int:
        return sum(n for _, n, _ in self.files)

    def format(self) -> str:
        lines = [f"reindexed {self.path}: {self.messages} messages in {len(self.files)} file(s)"]
        for name, n, why in self.files:
            lines.append(f"  {name}: {n} messages" + (f" (recovered; was: {why})" if why else ""))
        for m in self.moved:
            lines.append(f"  damaged original kept as {m}")
        return "\n".join(lines)


def _free_name(p: Path) -> Path:
    cand, i = p, 1
    while cand.exists():
        cand = p.with_name(f"{p.name}.{i}")
        i += 1
    return cand


def reindex(path: str | Path) -> ReindexReport:
    """What ``ros2 bag reindex`` does, plus recovery: every MCAP file of the folder is read from the
    start; a damaged or truncated one is rewritten with all its complete chunks (the original is kept
    as ``<file>.damaged``), and ``metadata.yaml`` is rebuilt from the files (an existing one is kept as
    ``metadata.yaml.orig``). Nothing is deleted. ValueError if ``path`` holds no MCAP file."""
    from mcap.writer import CompressionType, Writer

    path = Path(path)
    if not path.is_dir():
        raise ValueError(f"{path} is not a bag folder")
    files = mcap_files(path)
    if not files:
        raise ValueError(f"{path} holds no .mcap file: nothing to reindex")
    custom: dict[str, str] = {}
    topics: dict[str, tuple[str, list, int]] = {}
    per_file: list[tuple[str, Optional[int], int, int]] = []
    report: list[tuple[str, int, str]] = []
    moved: list[str] = []
    for f in files:
        rec = recover(f)
        msgs = [m for m in rec.messages if m[0] in rec.channels and rec.channels[m[0]][1] in rec.schemas]
        why = rec.problem if not rec.complete else (
            f"{rec.bad_chunks} chunk(s) with a bad CRC" if rec.bad_chunks else "")
        if why:
            keep = _free_name(f.with_name(f.name + ".damaged"))
            os.replace(f, keep)
            moved.append(keep.name)
            with open(f, "xb") as out:
                w = Writer(out, compression=CompressionType.ZSTD, enable_crcs=True, enable_data_crcs=True)
                w.start(profile="ros2", library="plannetx_ros reindex")
                sid = {i: w.register_schema(n, e, d) for i, (n, e, d) in rec.schemas.items()}
                cid = {i: w.register_channel(t, enc, sid[s], md) for i, (t, s, enc, md) in rec.channels.items()
                       if s in sid}
                for c, lt, pt, seq, data in msgs:
                    w.add_message(cid[c], lt, data, pt, seq)
                w.finish()
        for c, _lt, *_ in msgs:
            topic, sid_, _, md = rec.channels[c]
            typ = rec.schemas[sid_][0]
            if topic not in topics:
                try:
                    qos = yaml.safe_load(md.get("offered_qos_profiles", "")) or []
                except yaml.YAMLError:
                    qos = []
                topics[topic] = (typ, qos if isinstance(qos, list) else [], 0)
            t = topics[topic]
            topics[topic] = (t[0], t[1], t[2] + 1)
        try:
            old = _custom_data_of(f)
            custom.update(old)
        except Exception:  # noqa: BLE001 - provenance is best effort for a damaged file
            pass
        times = [m[1] for m in msgs]
        per_file.append((f.name, min(times) if times else None, max(times) if times else 0, len(msgs)))
        report.append((f.name, len(msgs), why))
    meta_path = path / METADATA
    if meta_path.exists():
        try:
            old = yaml.safe_load(meta_path.read_text())["rosbag2_bagfile_information"].get("custom_data") or {}
            custom = {**{str(k): str(v) for k, v in old.items()}, **custom}
        except Exception:  # noqa: BLE001
            pass
        keep = _free_name(path / (METADATA + ".orig"))
        os.replace(meta_path, keep)
        moved.append(keep.name)
    write_metadata(path, build_metadata(per_file, [(n, t, q, c) for n, (t, q, c) in topics.items()], custom))
    return ReindexReport(str(path), report, moved)


def _custom_data_of(f: Path) -> dict[str, str]:
    """custom_data of the ``rosbag2`` metadata record of a complete MCAP file ({} if none)."""
    from mcap.records import Metadata
    from mcap.stream_reader import StreamReader

    with open(f, "rb") as fh:
        for rec in StreamReader(fh).records:
            if isinstance(rec, Metadata) and rec.name == "rosbag2":
                meta = yaml.safe_load(rec.metadata.get("serialized_metadata", "")) or {}
                return {str(k): str(v) for k, v in (meta.get("custom_data") or {}).items()}
    return {}


# ---------------------------------------------------------------------------------------- outputs
BAG_ENTRIES = (METADATA, METADATA + ".tmp", "*.mcap", "*.mcap.damaged*", METADATA + ".orig*")


def prepare_output(path: Path, overwrite: bool, what: str = "output", owned: Sequence[str] = BAG_ENTRIES) -> None:
    """Make room for an output at ``path``: nothing to do if it does not exist; otherwise refused
    (ValueError) unless ``overwrite`` and the folder carries this package's marker, in which case only
    the entries matching ``owned`` (glob patterns, what the command writes) and the marker are
    removed; anything else in the folder is left alone (and the folder with it)."""
    if not path.exists() and not path.is_symlink():
        return
    if not overwrite:
        raise ValueError(f"{what} {path} already exists; choose a new name (or --overwrite if plannetx_ros wrote it)")
    if not (path.is_dir() and not path.is_symlink() and (path / MARKER).exists()):
        raise ValueError(f"{what} {path} exists and was not written by plannetx_ros (no {MARKER} in it); "
                         "refusing to replace it")
    for pattern in owned:
        for entry in path.glob(pattern):
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry)
            else:
                entry.unlink()
    (path / MARKER).unlink()
    if not any(path.iterdir()):
        path.rmdir()


def mark_output(path: Path, what: str) -> None:
    """Create folder ``path`` (or use the one :func:`prepare_output` left) with the marker that lets
    ``--overwrite`` replace its content later."""
    path.mkdir(parents=True, exist_ok=True)
    (path / MARKER).write_text(f"written by plannetx_ros ({what})\n")
