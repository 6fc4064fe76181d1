"""Exact CDR bytes of a ROS message object built by ``msg_adapters`` (no ROS graph needed).

``rclpy.serialization.serialize_message`` pads its output (ROS2_ON_PYPI.md section 6) and must not
produce bag payloads; this converts the rclpy message field by field (``get_fields_and_field_types``)
into rosbags' message classes and serializes with rosbags (the bytes rosbag2 would store).
"""
from __future__ import annotations

import re
from typing import Any

import numpy as np

_TS: Any = None
_NUMPY = {"double": np.float64, "float": np.float32, "int8": np.int8, "uint8": np.uint8, "int16": np.int16,
          "uint16": np.uint16, "int32": np.int32, "uint32": np.uint32, "int64": np.int64, "uint64": np.uint64,
          "octet": np.uint8, "char": np.uint8}
_SEQ = re.compile(r"^sequence<([^,>]+)(?:, ?\d+)?>$|^([^\[]+)\[\d*\]$")


def typestore() -> Any:
    """rosbags' Jazzy typestore (built once)."""
    global _TS
    if _TS is None:
        from rosbags.typesys import Stores, get_typestore

        _TS = get_typestore(Stores.ROS2_JAZZY)
    return _TS


def _full(t: str) -> str:
    pkg, name = t.split("/")[0], t.split("/")[-1]
    return f"{pkg}/msg/{name}"


def _convert(value: Any, t: str) -> Any:
    m = _SEQ.match(t)
    if m:
        inner = m.group(1) or m.group(2)
        if "/" in inner:
            return [_convert(v, inner) for v in value]
        if inner in ("string", "wstring"):
            return [str(v) for v in value]
        if inner == "boolean":
            return np.array([bool(v) for v in value], dtype=bool)
        if isinstance(value, (bytes, bytearray)):
            return np.frombuffer(bytes(value), dtype=np.uint8).copy()
        return np.array(list(value), dtype=_NUMPY[inner])
    if "/" in t:
        return to_rosbags(value, _full(t))
    if t in ("octet", "byte", "char") and isinstance(value, (bytes, bytearray)):
        return int(value[0])
    return value


def to_rosbags(msg: Any, typename: str) -> Any:
    """The rosbags message object of type ``typename`` ("pkg/msg/Type") equal to the rclpy ``msg``."""
    cls = typestore().types[typename]
    return cls(**{name: _convert(getattr(msg, name), t) for name, t in msg.get_fields_and_field_types().items()})


def to_cdr(msg: Any, typename: str) -> bytes:
    """Exact little-endian CDR of the rclpy message ``msg`` of type ``typename``."""
    return bytes(typestore().serialize_cdr(to_rosbags(msg, typename), typename))
