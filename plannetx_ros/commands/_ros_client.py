"""A small in-process ROS client (private Context, own domain) used by demo-nodes and bench-ros."""
from __future__ import annotations

import os
import threading
from typing import Any, Callable, Optional

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.signals import SignalHandlerOptions

from msg_adapters.switch import request_switch
from msg_adapters.topics import PLANNER_NODE_FQN


class RosClient:
    """A node in its own Context on ``domain_id``; ``spin_until(cond, timeout)`` spins until cond() is true."""

    def __init__(self, domain_id: int, name: str = "plannetx_client") -> None:
        # rclpy reads the discovery range from the environment at init; a user's setting wins
        os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=int(domain_id), signal_handler_options=SignalHandlerOptions.NO)
        self.node = Node(f"{name}_{os.getpid()}", context=self.ctx, start_parameter_services=False)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self._params: Optional[AsyncParameterClient] = None

    def spin_until(self, cond: Callable[[], bool], timeout: float) -> bool:
        import time

        end = time.monotonic() + timeout
        while not cond():
            left = end - time.monotonic()
            if left <= 0:
                return False
            self.executor.spin_once(timeout_sec=min(left, 0.05))
        return True

    def param_client(self, target: str = PLANNER_NODE_FQN, timeout: float = 20.0) -> AsyncParameterClient:
        if self._params is None:
            self._params = AsyncParameterClient(self.node, target)
            if not self._params.wait_for_services(timeout_sec=timeout):
                raise ValueError(f"no parameter services of {target} within {timeout:g} s")
        return self._params

    def set_planner(self, name: str, timeout: float = 20.0, parameter: str = "planner") -> tuple[bool, str]:
        """Set ``parameter`` (``planner``, or the ``prepare_planner`` probe) to ``name``; retries while the
        planner answers that the backend is still being built and sends again a request left unanswered
        (``msg_adapters.switch.request_switch``), until ``timeout``."""
        client = self.param_client(timeout=timeout)
        return request_switch(lambda: client.set_parameters([Parameter(parameter, Parameter.Type.STRING, name)]),
                              lambda fut, s: self.spin_until(fut.done, s), timeout, who="the planner node")

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


class SwapAt(threading.Thread):
    """Background thread: once ``/clock`` reaches ``t_swap_s`` (simulated), switch the planner to ``target``."""

    def __init__(self, domain_id: int, t_swap_s: float, target: str, timeout: float = 60.0) -> None:
        super().__init__(name="plannetx-swap", daemon=True)
        self.domain_id, self.t_swap_s, self.target, self.timeout = domain_id, t_swap_s, target, timeout
        self.result: Optional[tuple[bool, str]] = None
        self.error: Optional[str] = None
        self.clock_s = -1.0
        self._give_up = threading.Event()

    def stop(self) -> None:
        """Give up waiting for the swap time (the scenario is over); the thread then closes its node."""
        self._give_up.set()

    def run(self) -> None:
        from rosgraph_msgs.msg import Clock

        from msg_adapters.topics import CLOCK, EGO_STATE_TOPIC, LEAD_PREDICTION_TOPIC, SPEED_LIMIT_TOPIC, interface_qos

        try:
            client = RosClient(self.domain_id, "plannetx_swap")
        except Exception as exc:  # noqa: BLE001
            self.error = str(exc)
            return
        try:
            def on_clock(msg: Any) -> None:
                self.clock_s = max(self.clock_s, msg.clock.sec + msg.clock.nanosec * 1e-9)

            def on_ego(msg: Any) -> None:
                # the ego state carries the same simulated stamp as /clock, and the player waits for
                # this subscription before it starts (a /clock match can come late: seen once, the
                # scenario then ended before the swap)
                st = msg.header.stamp
                self.clock_s = max(self.clock_s, st.sec + st.nanosec * 1e-9)

            client.node.create_subscription(Clock, CLOCK, on_clock, interface_qos())
            client.param_client(timeout=self.timeout)
            ok, why = client.set_planner(self.target, self.timeout, parameter="prepare_planner")
            if not ok:  # the target cannot be built: say so instead of swapping mid-run
                self.result = (False, why)
            # Subscribing to the ego state only now lets the player (wait_for_subscribers) start after
            # this thread is ready to swap.
            # (the player counts the subscribers of all three scenario topics, so subscribe to all three)
            from std_msgs.msg import Float64MultiArray
            from trajectory_msgs.msg import JointTrajectory
            for msg_type, topic, cb in ((JointTrajectory, EGO_STATE_TOPIC, on_ego),
                                        (JointTrajectory, LEAD_PREDICTION_TOPIC, lambda m: None),
                                        (Float64MultiArray, SPEED_LIMIT_TOPIC, lambda m: None)):
                client.node.create_subscription(msg_type, topic, cb, interface_qos())
            due = lambda: self.clock_s >= self.t_swap_s - 1e-9  # noqa: E731
            if self.result is not None:
                pass
            elif client.spin_until(lambda: due() or self._give_up.is_set(), self.timeout) and due():
                self.result = client.set_planner(self.target, self.timeout)
            elif self._give_up.is_set():
                self.error = f"the scenario ended before simulated time {self.t_swap_s:g} s"
            else:
                self.error = f"simulated time never reached {self.t_swap_s:g} s"
        except Exception as exc:  # noqa: BLE001
            self.error = str(exc)
        finally:
            client.close()
