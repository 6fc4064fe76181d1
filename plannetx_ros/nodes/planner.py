"""The ``planner`` node (``/plannetx/planner``): plans on every ``scenario/ego_state`` with the latest
lead prediction and speed limit; publishes ``planner/plan``, ``planner/controls`` and ``planner/status``.

The ROS parameter ``planner`` switches the backend at runtime: validated in the on-set callback
(unknown name or a backend that fails to build -> rejected with the reason), applied atomically in
the post-set callback. The backends of ``preload_planners`` (default: all registered) are built, in
that order, before the node subscribes to its inputs: the player (which waits for the planner's
subscriptions) starts only then, so the first step never waits for a build and a switch to a
preloaded backend lands on the next plan. A backend left out of the preload is built in the
background on request (the switch is refused with a retry reason meanwhile; that warning is
throttled). Every plan's status carries its provenance (backend, checkpoint hash, OcpConfig hash).
A switch never stalls a cycle, and a cycle takes one snapshot of the active backend, so a plan is
never half-switched.
Bad input messages are rejected by ``msg_adapters`` (ValueError): logged (throttled), counted,
reported in ``planner/status``; nothing is planned on them. The lead prediction (31 points) is
received as raw CDR and read by ``msg_adapters.LeadCdrDecoder`` (~0.1 ms instead of ~0.8 ms for
rclpy's deserialization and ``msg_to_lead``); any message it declines takes the full path. Plan,
controls and status are published as CDR bytes (``msg_adapters.PlanCdrBuffer``, ``status_to_cdr``),
the plan and controls before the status is built. The node is spun by the ``direct`` executor
(``nodes/_executor.py``) unless its ``executor`` parameter names another.
"""
from __future__ import annotations

import math
import time
from typing import Any, Optional

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.exceptions import ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

import msg_adapters as ma
from msg_adapters.diagnostics import ERROR, WARN
from msg_adapters.switch import BUILDING, REJECTED, switch_reason
from msg_adapters.topics import (
    CONTROLS,
    EGO_STATE,
    LEAD_PREDICTION,
    NAMESPACE,
    PLAN,
    PLANNER_NODE,
    PLANNER_STATUS,
    SPEED_LIMIT,
    interface_qos,
)
from plannetx_ros.core.planners import available_planners
from plannetx_ros.core.runtime.planner import (
    MISSING_LEAD_POLICIES,
    STALE_LEAD_POLICIES,
    BackendPool,
    InputBuffer,
    PlannerRuntimeConfig,
    braking_fallback,
)
from plannetx_ros.offline.provenance import planner_provenance

from ._common import declare_ocp, descriptor, executor_descriptor, run_main

BUILDING_TEXT = "is being built; retry in a moment"
_DYNAMIC = ("planner", "max_input_age_s", "stale_lead_policy", "missing_lead_policy", "sync_window_s")


class PlannerNode(Node):
    """Thin shell around ``BackendPool`` + ``InputBuffer`` (plannetx_ros.core.runtime)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(PLANNER_NODE, namespace=kwargs.pop("namespace", NAMESPACE), **kwargs)
        self.cfg = declare_ocp(self)
        names = available_planners()
        d = self.declare_parameter
        d("planner", "mpc", descriptor("active backend; switchable at runtime",
                                       constraints=f"one of: {', '.join(names)}"))
        d("preload_planners", Parameter.Type.STRING_ARRAY,
          descriptor("backends built at start-up, in this order, before the node subscribes (empty = all registered)",
                     read_only=True))
        d("max_input_age_s", 0.5, descriptor("lead prediction / speed limit older than this (ego stamp minus input "
                                             "stamp, s) is stale", float_range=(0.0, 3600.0)))
        d("stale_lead_policy", "brake", descriptor("what a stale lead prediction does",
                                                   constraints=f"one of: {', '.join(STALE_LEAD_POLICIES)}"))
        d("missing_lead_policy", "free_road", descriptor("what happens before any lead prediction arrived",
                                                         constraints=f"one of: {', '.join(MISSING_LEAD_POLICIES)}"))
        d("sync_window_s", 0.05, descriptor("wall time an ego state waits for the lead prediction and speed limit "
                                            "with its stamp (0 = never wait)", float_range=(0.0, 10.0)))
        d("prepare_planner", "", descriptor("set to a backend name to have it built ahead of a switch; the set "
                                            "succeeds once it is built (a probe, switches nothing)"))
        d("frame_id", "road", descriptor("header.frame_id of published trajectories", read_only=True))
        d("qos_depth", 10, descriptor("queue depth of every topic", read_only=True, int_range=(1, 10000)))
        d("executor", "direct", executor_descriptor())  # the planner's default: least latency (nodes/_executor.py)
        try:
            preload = list(self.get_parameter("preload_planners").value or [])
        except ParameterUninitializedException:
            preload = []
        self.runtime = self._runtime_from({})
        self.frame_id = self.get_parameter("frame_id").value
        self._msgs = ma.PlanCdrBuffer(self.cfg.horizon, self.cfg.t_d, self.frame_id)
        self._lead_cdr = ma.LeadCdrDecoder(self.cfg.horizon, self.cfg.t_d)
        self.leads_fast = 0  # lead predictions read by the raw-CDR fast path (the rest: full path)
        t_build = time.perf_counter()
        self.pool = BackendPool(self.cfg, self.runtime.planner, preload=tuple(preload) or names, background=False)
        self.get_logger().info(f"built {', '.join(self.pool.built())} in {time.perf_counter() - t_build:.2f} s")
        self._provenance: dict[str, dict[str, str]] = {}
        self.inputs = InputBuffer(self.cfg, self.runtime)
        self.invalid_inputs = 0
        self.last_invalid = ""
        self.plans = 0
        self.last_switch = ""
        self._last_stamp: Optional[int] = None
        self._pending: Optional[tuple[np.ndarray, int, float]] = None
        self._warned: dict[str, float] = {}

        depth = int(self.get_parameter("qos_depth").value)
        qos = interface_qos(depth)
        group = MutuallyExclusiveCallbackGroup()  # all planning state; parameter services run beside it
        self.pub_plan = self.create_publisher(JointTrajectory, PLAN, qos)
        self.pub_controls = self.create_publisher(JointTrajectory, CONTROLS, qos)
        self.pub_status = self.create_publisher(DiagnosticArray, PLANNER_STATUS, qos)
        self.create_subscription(JointTrajectory, LEAD_PREDICTION, self._on_lead, qos, callback_group=group,
                                 raw=True)
        self.create_subscription(Float64MultiArray, SPEED_LIMIT, self._on_limit, qos, callback_group=group)
        self.create_subscription(JointTrajectory, EGO_STATE, self._on_ego, qos, callback_group=group)
        self._sync_timer = self.create_timer(max(self.runtime.sync_window_s, 1e-3), self._on_sync_timeout,
                                             callback_group=group)
        self._sync_timer.cancel()
        self.add_on_set_parameters_callback(self._validate)
        self.add_post_set_parameters_callback(self._apply)
        self.get_logger().info(f"planner {self.runtime.planner!r} ready (horizon {self.cfg.horizon}, "
                               f"t_d {self.cfg.t_d} s); "
                               f"registered: {', '.join(names)}")

    # ------------------------------------------------------------------ parameters
    def _runtime_from(self, changes: dict[str, Any]) -> PlannerRuntimeConfig:
        values = {n: self.get_parameter(n).value for n in _DYNAMIC}
        values.update(changes)
        return PlannerRuntimeConfig(planner=values["planner"], max_input_age_s=values["max_input_age_s"],
                                    stale_lead_policy=values["stale_lead_policy"],
                                    missing_lead_policy=values["missing_lead_policy"],
                                    sync_window_s=values["sync_window_s"])

    def _validate(self, params: list[Parameter]) -> SetParametersResult:
        for p in params:
            if p.name == "prepare_planner" and p.value:
                # a probe: succeeds once the backend is built (building it in the background), switches nothing
                try:
                    if not self.pool.ready(p.value):
                        reason = switch_reason(BUILDING, f"planner {p.value!r} {BUILDING_TEXT}")
                        return SetParametersResult(successful=False, reason=reason)
                except ValueError as exc:
                    return SetParametersResult(successful=False, reason=switch_reason(REJECTED, str(exc)))
        changes = {p.name: p.value for p in params if p.name in _DYNAMIC}
        if not changes:
            return SetParametersResult(successful=True)
        try:
            self._runtime_from(changes)
            if "planner" in changes and not self.pool.ready(changes["planner"]):
                # never build inside this callback (the executor is single-threaded): the build runs
                # in the background and the client retries (`plannetx-ros swap` does, on the code)
                reason = switch_reason(BUILDING, f"planner {changes['planner']!r} {BUILDING_TEXT}")
                self.get_logger().warning(f"rejected parameter change {changes}: {reason}", throttle_duration_sec=5.0)
                return SetParametersResult(successful=False, reason=reason)
        except ValueError as exc:
            reason = switch_reason(REJECTED, str(exc))
            self.get_logger().warning(f"rejected parameter change {changes}: {reason}", throttle_duration_sec=5.0)
            return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _apply(self, params: list[Parameter]) -> None:
        changes = {p.name: p.value for p in params if p.name in _DYNAMIC}
        if not changes:
            return
        self.runtime = self._runtime_from({})
        self.inputs.runtime = self.runtime
        if "planner" in changes:
            old, new = self.pool.switch(changes["planner"])
            if old != new:
                self.last_switch = f"{old}->{new}"
                self.get_logger().info(f"switched planner {old} -> {new}")
                self._publish_event("switch", f"switched planner {old} -> {new}", 0)

    # ------------------------------------------------------------------ inputs
    def _reject(self, topic: str, exc: Exception, msg: Any) -> None:
        self.invalid_inputs += 1
        self.last_invalid = str(exc) if str(exc).startswith(topic) else f"{topic}: {exc}"
        now = time.monotonic()
        if now - self._warned.get(topic, -math.inf) > 1.0:  # throttled: once per second per topic
            self._warned[topic] = now
            self.get_logger().warning(f"invalid {topic} ignored ({self.invalid_inputs} so far): {exc}")
        try:
            stamp = ma.msg_stamp_ns(msg)
        except ValueError:
            stamp = self.get_clock().now().nanoseconds
        self._publish_event("invalid_input", self.last_invalid, stamp, level=ERROR)

    def _on_lead(self, raw: bytes) -> None:
        fast = self._lead_cdr.decode(raw)
        if fast is None:  # not the canonical layout (or invalid): the full path decides and names the error
            msg: Any = None
            try:
                msg = deserialize_message(raw, JointTrajectory)
                fast = ma.msg_to_lead(msg, self.cfg.horizon, self.cfg.t_d)
            except ValueError as exc:
                return self._reject("lead_prediction", exc, msg)
            except Exception as exc:  # noqa: BLE001  (undecodable bytes: never crash the node)
                return self._reject("lead_prediction", ValueError(f"undecodable CDR ({exc})"), msg)
        else:
            self.leads_fast += 1
        lead, stamp = fast
        self.inputs.set_lead(lead, stamp)
        self._maybe_plan_pending()

    def _on_limit(self, msg: Float64MultiArray) -> None:
        try:
            limit = ma.msg_to_speed_limit(msg)
        except ValueError as exc:
            return self._reject("speed_limit", exc, msg)
        self.inputs.set_limit(limit, time.monotonic())
        self._maybe_plan_pending()

    def _on_ego(self, msg: JointTrajectory) -> None:
        try:
            x0, stamp = ma.msg_to_state(msg)
        except ValueError as exc:
            return self._reject("ego_state", exc, msg)
        if self._pending is not None:  # a newer state arrived: answer the pending one first
            self._plan_pending()
        self._pending = (x0, stamp, time.monotonic())
        if self.runtime.sync_window_s <= 0.0 or self.inputs.ready_for(stamp):
            self._plan_pending()
        else:
            self._sync_timer.timer_period_ns = int(self.runtime.sync_window_s * 1e9)
            self._sync_timer.reset()

    def _maybe_plan_pending(self) -> None:
        if self._pending is not None and self.inputs.ready_for(self._pending[1]):
            self._plan_pending()

    def _on_sync_timeout(self) -> None:
        self._sync_timer.cancel()
        if self._pending is not None:
            self._plan_pending()

    # ------------------------------------------------------------------ planning
    def _plan_pending(self) -> None:
        self._sync_timer.cancel()
        x0, stamp, t_recv = self._pending
        self._pending = None
        if self._last_stamp is not None and stamp < self._last_stamp:
            self.pool.reset_all()  # time went back (a new scenario / a replay): forget warm starts
        self._last_stamp = stamp
        backend, planner = self.pool.active()  # one snapshot: never a half-switched plan
        try:
            decision = self.inputs.decide(x0, stamp, time.monotonic())
        except ValueError as exc:
            return self._reject("inputs", exc, None)
        if decision.problem is None:
            plan = braking_fallback(self.cfg, x0, backend, decision.reason, fallback=False)
        else:
            try:
                plan = planner.plan(decision.problem)
            except ValueError as exc:
                return self._reject("inputs", exc, None)
            except Exception as exc:  # noqa: BLE001 - a backend bug must not take the node down
                self.get_logger().error(f"backend {backend!r} raised {type(exc).__name__}: {exc}; braking plan")
                plan = braking_fallback(self.cfg, x0, backend, f"backend raised {type(exc).__name__}: {exc}")
        if not (np.all(np.isfinite(plan.states)) and np.all(np.isfinite(plan.controls))):
            plan = braking_fallback(self.cfg, x0, backend, "backend returned NaN/Inf")
        traj, ctrl = self._msgs.fill(plan, stamp)  # serialized once, numbers refilled in place (bytes)
        self.pub_plan.publish(traj)
        self.pub_controls.publish(ctrl)
        self.plans += 1
        extra = dict(decision.report)
        extra.update(self._counters(), event="plan", latency_s=time.monotonic() - t_recv)
        extra.update(self._provenance_of(backend, planner))
        self.pub_status.publish(ma.status_to_cdr(plan.status, stamp, backend, extra))  # serialized here: cheaper

    def _provenance_of(self, backend: str, planner: Any) -> dict[str, str]:
        if backend not in self._provenance:
            self._provenance[backend] = planner_provenance(planner, self.cfg)
        return self._provenance[backend]

    def _counters(self) -> dict[str, Any]:
        return {"invalid_inputs": self.invalid_inputs, "last_invalid": self.last_invalid, "plans": self.plans,
                "switches": self.pool.switches, "last_switch": self.last_switch}

    def _publish_event(self, event: str, message: str, stamp_ns: int, level: int = WARN) -> None:
        values = {"planner": self.pool.active()[0], "backend": self.pool.active()[0], "event": event}
        values.update(self._counters())
        self.pub_status.publish(ma.diagnostic_cdr(ma.PLANNER_STATUS_NAME, stamp_ns, level, message, values))


def main(args: Optional[list[str]] = None) -> int:
    """Console script ``planner`` (``ros2 run plannetx_ros planner``)."""
    # Single-threaded by default (the ``direct`` executor): measured ~1 ms less latency and no multi-second
    # tail compared with rclpy's MultiThreadedExecutor, and fewer per-callback costs than its
    # SingleThreadedExecutor (BENCHMARKS.md, ROS latency); switches never build inside a callback (see _validate).
    return run_main(PlannerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
