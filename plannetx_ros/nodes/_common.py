"""Helpers shared by the nodes: parameter descriptors, the OCP parameters, the Jazzy main().

The topic contract (namespace, names, types, QoS) lives in :mod:`msg_adapters.topics`.
"""
from __future__ import annotations

import dataclasses
from typing import Any, Callable, Optional, Sequence

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import NameValidationException, ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from plannetx_ros.core.config import OcpConfig


def descriptor(description: str, *, read_only: bool = False, float_range: Optional[tuple[float, float]] = None,
               int_range: Optional[tuple[int, int]] = None, constraints: str = "") -> ParameterDescriptor:
    """A ParameterDescriptor with description, optional range and read-only flag."""
    d = ParameterDescriptor(description=description, read_only=read_only, additional_constraints=constraints)
    if float_range is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float(float_range[0]), to_value=float(float_range[1]),
                                                     step=0.0)]
    if int_range is not None:
        d.integer_range = [IntegerRange(from_value=int(int_range[0]), to_value=int(int_range[1]), step=1)]
    return d


def declare_ocp(node: Node) -> OcpConfig:
    """Declare read-only ``ocp.<field>`` parameters (defaults: OcpConfig(), i.e. params/ocp.yaml) and build it."""
    values = {}
    for f in dataclasses.fields(OcpConfig):
        default = getattr(OcpConfig(), f.name)
        p = node.declare_parameter(f"ocp.{f.name}", default,
                                   descriptor(f"OCP constant {f.name} (SI units, see params/ocp.yaml)", read_only=True))
        values[f.name] = p.value
    return OcpConfig(**values)


EXECUTORS = ("single", "multi", "direct")  # direct: nodes/_executor.py (reused wait set, synchronous dispatch)

# What a node's construction raises for an invalid configuration: our ValueError, rclpy's parameter
# type/range errors (``-p name:=value`` of the wrong type or outside the descriptor's range) and
# invalid node or topic names.
CONFIG_ERRORS: tuple[type[BaseException], ...] = (ValueError, ParameterException, NameValidationException)


def executor_descriptor() -> ParameterDescriptor:
    """The descriptor of the read-only ``executor`` parameter (a node may declare it with its own default)."""
    return descriptor("the executor that spins the node: single (rclpy's), direct (rclpy's callbacks with a reused "
                      "wait set and no Task per callback: the least latency), multi (runs the parameter services "
                      "beside a long plan)", read_only=True, constraints=f"one of: {', '.join(EXECUTORS)}")


def declare_executor(node: Node) -> tuple[str, int]:
    """Declare the read-only ``executor`` (single | multi | direct) and ``executor_threads`` parameters (unless
    the node declared them) and return their values, validated."""
    if not node.has_parameter("executor"):
        node.declare_parameter("executor", "single", executor_descriptor())
    if not node.has_parameter("executor_threads"):
        node.declare_parameter("executor_threads", 2, descriptor("threads of the multi executor", read_only=True,
                                                                 int_range=(2, 64)))
    kind = str(node.get_parameter("executor").value)
    if kind not in EXECUTORS:
        raise ValueError(f"executor must be one of {', '.join(EXECUTORS)}, got {kind!r}")
    return kind, int(node.get_parameter("executor_threads").value)


def run_main(make_node: Callable[..., Node], args: Optional[Sequence[str]] = None,
             until: Optional[Callable[[Node], bool]] = None) -> int:
    """The Jazzy main(): init, build the node, spin it with the executor its ``executor`` parameter names
    (optionally until ``until(node)``), clean shutdown. An invalid configuration (see ``CONFIG_ERRORS``)
    is logged as one line and exits with 2."""
    from rclpy.executors import Executor, MultiThreadedExecutor, SingleThreadedExecutor

    from plannetx_ros.core.threads import limit_blas_threads

    from ._executor import DirectExecutor

    limit_blas_threads(1)
    rclpy.init(args=args)
    node = None
    rc = 0
    try:
        node = make_node()
        kind, threads = declare_executor(node)
        # (rclpy.experimental's EventsExecutor does not answer parameter services in Jazzy)
        executor: Executor = (SingleThreadedExecutor() if kind == "single" else DirectExecutor() if kind == "direct"
                              else MultiThreadedExecutor(num_threads=threads))
        executor.add_node(node)
        if until is None:
            executor.spin()
        else:
            while rclpy.ok() and not until(node):
                executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except CONFIG_ERRORS as exc:  # invalid configuration: say why in one line and exit non-zero
        rclpy.logging.get_logger(getattr(make_node, "__name__", "node")).fatal(f"invalid configuration: {exc}")
        rc = 2
    finally:
        if node is not None:
            close = getattr(node, "close", None)
            if close is not None:
                close()
            node.destroy_node()
        rclpy.try_shutdown()
    return rc


def get_params(node: Node, names: Sequence[str]) -> dict[str, Any]:
    """Current values of the named parameters."""
    return {n: node.get_parameter(n).value for n in names}
