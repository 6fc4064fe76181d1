"""A minimal rclpy relay for `plannetx-ros bench-ros latency --floor`: the transport floor.

On every ``scenario/ego_state`` it publishes a pre-built 31-point ``planner/plan`` with the same
stamp and a ``planner/status`` whose solve time is 0, from one node with no parameter services and
no planning. It also subscribes to ``scenario/lead_prediction`` and ``scenario/speed_limit`` as raw
bytes and drops them, so it receives what the planner receives for each plan (three messages, whose
arrival also wakes its process before the ego state comes) and the difference is the planner's own
work. Whatever latency this relay shows is what rclpy, Fast DDS and the machine cost for the two
hops; the planner node's own work comes on top of it. It spins the planner's default executor
(``direct``, ``plannetx_ros/nodes/_executor.py``) unless ``--executor single`` asks for rclpy's
``SingleThreadedExecutor``, so the floor and the planner differ only by what the planner node does.
``--namespace`` moves it off the planner's topics (the benchmark runs both side by side and
alternates between them). Run as ``python -m plannetx_ros.commands._relay [--namespace NS]
[--executor direct|single]`` in the benchmark's ROS domain.
"""
from __future__ import annotations

import sys
import time
from typing import Any, Optional

import numpy as np


def main(argv: Optional[list[str]] = None) -> int:
    import argparse

    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray
    from trajectory_msgs.msg import JointTrajectory

    import msg_adapters as ma
    from msg_adapters.topics import (
        CONTROLS,
        EGO_STATE,
        LEAD_PREDICTION,
        NAMESPACE,
        PLAN,
        PLANNER_STATUS,
        SPEED_LIMIT,
        interface_qos,
    )

    from ..core.config import OcpConfig
    from ..core.types import Plan, PlanStatus
    from ..nodes._executor import DirectExecutor

    parser = argparse.ArgumentParser(prog="python -m plannetx_ros.commands._relay")
    parser.add_argument("--namespace", default=NAMESPACE, help="namespace of its topics (default %(default)s)")
    parser.add_argument("--executor", choices=("direct", "single"), default="direct")
    opts, ros_args = parser.parse_known_args(sys.argv[1:] if argv is None else argv)
    rclpy.init(args=ros_args)
    node = Node("relay", namespace=opts.namespace, start_parameter_services=False)
    cfg = OcpConfig()
    n = cfg.horizon
    plan = Plan(np.zeros((n + 1, 4)), np.zeros(n), PlanStatus(planner="relay", success=True,
                                                             solver_status="optimal", solve_time_s=0.0))
    msgs = ma.PlanCdrBuffer(n, cfg.t_d, "road")
    qos = interface_qos(10)
    pub_plan = node.create_publisher(JointTrajectory, PLAN, qos)
    pub_ctrl = node.create_publisher(JointTrajectory, CONTROLS, qos)
    pub_status = node.create_publisher(DiagnosticArray, PLANNER_STATUS, qos)

    def on_ego(msg: Any) -> None:
        t0 = time.monotonic()
        _x0, stamp = ma.msg_to_state(msg)
        traj, ctrl = msgs.fill(plan, stamp)
        pub_plan.publish(traj)
        pub_ctrl.publish(ctrl)
        pub_status.publish(ma.status_to_cdr(plan.status, stamp, "relay",
                                            {"event": "plan", "latency_s": time.monotonic() - t0}))

    node.create_subscription(JointTrajectory, LEAD_PREDICTION, lambda raw: None, qos, raw=True)
    node.create_subscription(Float64MultiArray, SPEED_LIMIT, lambda raw: None, qos, raw=True)
    node.create_subscription(JointTrajectory, EGO_STATE, on_ego, qos)
    executor: Executor = DirectExecutor() if opts.executor == "direct" else SingleThreadedExecutor()
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
