"""The ``scenario_player`` node (``/plannetx/scenario_player``): drives a synthetic scenario in closed
loop through the planner. Publishes ``scenario/ego_state``, ``scenario/lead_prediction``,
``scenario/speed_limit``, ``scenario/status`` and ``/clock`` (simulated time); applies the first
control of ``planner/controls``.

Lockstep (default): publish step k (stamp = start_time + k t_d), wait for the controls with that
stamp (``plan_timeout_s`` per try, ``plan_retries`` re-publications, then the braking control is
applied and the timeout reported), apply for one step, advance simulated time. After the last step
the final state is published and its plan awaited, so the bag holds the whole trajectory.
Real-time: a wall-clock timer at ``rate_hz`` applies the latest plan's control for the current time.
"""
from __future__ import annotations

import time
from typing import Any, Optional

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

import msg_adapters as ma
from msg_adapters.diagnostics import ERROR, OK, WARN
from msg_adapters.topics import (
    CLOCK,
    CONTROLS,
    EGO_STATE,
    LEAD_PREDICTION,
    LOGGER_STATUS,
    NAMESPACE,
    PLAYER_NODE,
    SCENARIO_STATUS,
    SPEED_LIMIT,
    interface_qos,
    logger_status_qos,
)
from plannetx_ros.core.runtime.player import PLAYER_MODES, PlayerConfig, braking_control, control_at
from plannetx_ros.core.scenarios import SCENARIO_KINDS
from plannetx_ros.core.sim.closed_loop import COLLISION, ClosedLoopSim

from ._common import declare_ocp, descriptor, run_main

LOGGER_CONFIRM_S = 5.0  # wall s: the longest the player waits at its end for the logger to report its messages


class ScenarioPlayerNode(Node):
    """Thin shell around ``ClosedLoopSim`` (plannetx_ros.core.sim)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(PLAYER_NODE, namespace=kwargs.pop("namespace", NAMESPACE), **kwargs)
        self.cfg = declare_ocp(self)
        ro = dict(read_only=True)
        d = self.declare_parameter
        d("scenario", "braking", descriptor("scenario kind, or '<kind>_<seed>'",
                                            constraints=f"one of: {', '.join(SCENARIO_KINDS)}", **ro))
        d("seed", 0, descriptor("scenario seed (ignored when the name carries one)", int_range=(0, 2 ** 31 - 1), **ro))
        d("mode", "lockstep", descriptor("lockstep or realtime", constraints=f"one of: {', '.join(PLAYER_MODES)}",
                                         **ro))
        d("rate_hz", 0.0, descriptor("realtime tick rate (0 = 1/t_d)", float_range=(0.0, 1000.0), **ro))
        d("plan_timeout_s", 1.0, descriptor("lockstep: wall time to wait for a plan per try",
                                            float_range=(0.001, 3600.0), **ro))
        d("plan_retries", 2, descriptor("lockstep: re-publications before the braking control is applied",
                                        int_range=(0, 1000), **ro))
        d("min_step_period_s", 0.0, descriptor("lockstep: minimum wall time per step (0 = as fast as plans come)",
                                               float_range=(0.0, 10.0), **ro))
        d("wait_for_subscribers", 1, descriptor("start once this many subscribers see scenario/ego_state",
                                                int_range=(0, 100), **ro))
        d("wait_for_logger", False, descriptor("also wait until mcap_logger/status reports every recorded topic "
                                               "connected (so the bag holds step 0)", **ro))
        d("wait_for_planner_s", 30.0, descriptor("start anyway after this wall time", float_range=(0.0, 3600.0), **ro))
        d("start_time_s", 0.0, descriptor("simulated time of step 0 (s)", float_range=(0.0, 1e9), **ro))
        d("exit_on_done", False, descriptor("exit the process when the scenario ends", **ro))
        d("frame_id", "road", descriptor("header.frame_id of published trajectories", **ro))
        d("qos_depth", 10, descriptor("queue depth of every topic", int_range=(1, 10000), **ro))
        names = [f.name for f in PlayerConfig.__dataclass_fields__.values()]
        self.config = PlayerConfig(**{n: self.get_parameter(n).value for n in names})
        self.scenario = self.config.make(self.cfg)
        self.sim = ClosedLoopSim(self.scenario, self.cfg)
        self._td_ns = int(round(self.cfg.t_d * 1e9))
        self._t0_ns = int(round(self.config.start_time_s * 1e9))
        qos = interface_qos(int(self.get_parameter("qos_depth").value))
        self.pub_clock = self.create_publisher(Clock, CLOCK, qos)
        self.pub_lead = self.create_publisher(JointTrajectory, LEAD_PREDICTION, qos)
        self.pub_limit = self.create_publisher(Float64MultiArray, SPEED_LIMIT, qos)
        self.pub_ego = self.create_publisher(JointTrajectory, EGO_STATE, qos)
        self.pub_status = self.create_publisher(DiagnosticArray, SCENARIO_STATUS, qos)
        self._controls_sub = self.create_subscription(JointTrajectory, CONTROLS, self._on_controls, qos)
        self._logger_ready = not self.config.wait_for_logger
        self._logger_counts: dict[str, int] = {}  # what mcap_logger/status says it recorded, per topic
        self.published: dict[str, int] = {}       # what this node published, per fully qualified topic
        self._finished_at = 0.0
        if self.config.wait_for_logger:
            self._logger_sub = self.create_subscription(DiagnosticArray, LOGGER_STATUS, self._on_logger_status,
                                                        logger_status_qos())
        self.finished = False
        self.running = False
        self.timeouts = 0
        self.no_plan_steps = 0
        self.invalid_controls = 0
        self.last_event = ""
        self._await: Optional[int] = None  # stamp of the step waiting for its plan (lockstep)
        self._final = False                # waiting for the plan of the final state
        self._tries = 0
        self._deadline = 0.0
        self._last_pub = 0.0
        self._latest: tuple[Optional[Any], Optional[int]] = (None, None)
        self._started_wait = time.monotonic()
        self._pace_timer = None
        self._wait_timer = self.create_timer(0.02, self._on_wait)
        self._watchdog = None
        self.get_logger().info(f"scenario {self.scenario.name} ({self.scenario.description}), "
                               f"{self.sim.n_steps} steps, {self.config.mode}")

    # ------------------------------------------------------------------ start
    def _on_logger_status(self, msg: DiagnosticArray) -> None:
        try:
            counts, _, values = ma.msg_to_logger_status(msg)
            self._logger_ready = int(values["connected"]) >= int(values["topics"])
            self._logger_counts = counts
        except (ValueError, KeyError):
            pass

    def _on_wait(self) -> None:
        n = self.config.wait_for_subscribers
        subs = min(self.pub_ego.get_subscription_count(), self.pub_lead.get_subscription_count(),
                   self.pub_limit.get_subscription_count())
        # lockstep also needs the way back matched (planner/controls -> us), or the first plan is lost
        back = self._controls_sub.get_publisher_count() >= 1 or n == 0 or self.config.mode != "lockstep"
        ready = subs >= n and back and self._logger_ready
        waited = time.monotonic() - self._started_wait
        if not ready and waited < self.config.wait_for_planner_s:
            return
        if not ready:
            self.get_logger().warning(f"starting with {subs} subscriber(s), logger ready {self._logger_ready}, "
                                      f"after {waited:.1f} s")
        self._wait_timer.cancel()
        self.destroy_timer(self._wait_timer)
        self.running = True
        if self.config.mode == "lockstep":
            period = min(0.05, self.config.plan_timeout_s / 2)
            self._watchdog = self.create_timer(period, self._on_watchdog)
            self._publish_step()
        else:
            rate = self.config.rate_hz or 1.0 / self.cfg.t_d
            self._publish_step()
            self._watchdog = self.create_timer(1.0 / rate, self._on_realtime_tick)

    # ------------------------------------------------------------------ publishing
    def stamp_ns(self, k: Optional[int] = None) -> int:
        return self._t0_ns + (self.sim.k if k is None else k) * self._td_ns

    def _publish_step(self) -> None:
        obs = self.sim.observe()
        stamp = self.stamp_ns()
        self.pub_clock.publish(ma.clock_msg(stamp))
        self.pub_lead.publish(ma.lead_to_msg(obs.lead, stamp, self.cfg.t_d, self.config.frame_id))
        self.pub_limit.publish(ma.speed_limit_to_msg(obs.speed_limit))
        self.pub_ego.publish(ma.state_to_msg(obs.x0, stamp, self.config.frame_id))
        for pub in (self.pub_clock, self.pub_lead, self.pub_limit, self.pub_ego):
            self.published[pub.topic_name] = self.published.get(pub.topic_name, 0) + 1
        self._await = stamp
        self._tries += 1
        self._last_pub = time.monotonic()
        self._deadline = self._last_pub + self.config.plan_timeout_s

    def _publish_status(self, events: list) -> None:
        obs = self.sim.observe()
        for e in events:
            self.last_event = f"t={e.t:.1f}s {e.kind}: {e.detail}"
            if e.kind == COLLISION:
                self.get_logger().error(self.last_event)
        collided = self.sim.result().collided
        level = ERROR if collided else (WARN if self.timeouts or self.no_plan_steps else OK)
        values = {"scenario": self.scenario.name, "kind": self.scenario.kind, "seed": self.scenario.seed,
                  "mode": self.config.mode, "step": self.sim.k, "steps": self.sim.n_steps, "t_s": self.sim.t,
                  "done": self.sim.done, "collision": collided, "events": len(self.sim.events),
                  "timeouts": self.timeouts, "no_plan_steps": self.no_plan_steps,
                  "invalid_controls": self.invalid_controls, "lead": obs.lead_name, "gap_m": obs.gap,
                  "last_event": self.last_event}
        msg = "done" if self.sim.done else f"step {self.sim.k}/{self.sim.n_steps}"
        self.pub_status.publish(ma.diagnostic_msg(ma.PLAYER_STATUS_NAME, self.stamp_ns(), level, msg, values))
        self.published[self.pub_status.topic_name] = self.published.get(self.pub_status.topic_name, 0) + 1

    # ------------------------------------------------------------------ closing the loop
    def _on_controls(self, msg: JointTrajectory) -> None:
        try:
            u, stamp = ma.msg_to_controls(msg)
        except ValueError as exc:
            self.invalid_controls += 1
            self.get_logger().warning(f"invalid controls ignored: {exc}", throttle_duration_sec=1.0)
            return
        self._latest = (u, stamp)
        if self.config.mode == "lockstep" and self.running and stamp == self._await:
            self._await = None
            if self._final:
                return self._finish()
            self._advance(float(u[0]))

    def _advance(self, u0: float) -> None:
        self._tries = 0
        events = self.sim.step(u0)
        self._publish_status(events)
        if self.sim.done and self.config.mode == "realtime":
            return self._finish()
        if self.sim.done:
            self._final = True
        wait = self._last_pub + self.config.min_step_period_s - time.monotonic()
        if self.config.mode == "lockstep" and wait > 0:
            self._pace_timer = self.create_timer(wait, self._on_pace)
        elif self.config.mode == "lockstep":
            self._publish_step()

    def _on_pace(self) -> None:
        self.destroy_timer(self._pace_timer)
        self._pace_timer = None
        self._publish_step()

    def _on_watchdog(self) -> None:
        if self._await is None or time.monotonic() < self._deadline:
            return
        self.timeouts += 1
        self.get_logger().warning(f"no plan for stamp {self._await} after {self.config.plan_timeout_s:g} s "
                                  f"(try {self._tries}, {self.timeouts} timeouts)")
        if self._tries <= self.config.plan_retries:
            return self._publish_step()
        self._await = None
        if self._final:
            return self._finish()
        self.last_event = f"t={self.sim.t:.1f}s plan_timeout: braking control applied"
        self.no_plan_steps += 1
        self._advance(braking_control(self.cfg, self.sim.x))

    def _on_realtime_tick(self) -> None:
        if self.finished:
            return
        u, stamp = self._latest
        u0 = control_at(u, stamp, self.stamp_ns(), self.cfg.t_d)
        if u0 is None:
            self.no_plan_steps += 1
            u0 = braking_control(self.cfg, self.sim.x)
        self._advance(u0)
        if not self.finished:
            self._publish_step()

    def _finish(self) -> None:
        if self._watchdog is not None:
            self._watchdog.cancel()
        self.running = False
        self.finished = True
        self._finished_at = time.monotonic()
        s = self.sim.result().summary()
        self.get_logger().info(f"scenario {self.scenario.name} done: {self.sim.n_steps} steps, "
                               f"collision={s['collision']}, "
                               f"min gap {s['min_gap_m']:.2f} m, timeouts {self.timeouts}")

    def done(self) -> bool:
        """True once the scenario finished and exit_on_done is set (main() then returns); with
        wait_for_logger, only once the logger reports every message this node published (samples a
        subscriber has not taken yet are lost when their publisher's process exits), or after
        ``LOGGER_CONFIRM_S``."""
        if not (self.finished and self.config.exit_on_done):
            return False
        if not self.config.wait_for_logger:
            return True
        missing = {t: n - self._logger_counts[t] for t, n in self.published.items()
                   if t in self._logger_counts and self._logger_counts[t] < n}
        if not missing:
            return True
        if time.monotonic() - self._finished_at > LOGGER_CONFIRM_S:
            self.get_logger().warning(f"exiting although the logger has not reported {missing} message(s) yet")
            return True
        return False


def main(args: Optional[list[str]] = None) -> int:
    """Console script ``scenario_player`` (``ros2 run plannetx_ros scenario_player``)."""
    return run_main(ScenarioPlayerNode, args, until=lambda node: node.done())


if __name__ == "__main__":
    raise SystemExit(main())
