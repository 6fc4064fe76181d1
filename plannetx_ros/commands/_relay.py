"""A minimal rclpy relay for `plannetx-ros bench-ros latency --floor`: the transport floor.

On every ``scenario/ego_state`` it publishes a pre-built 31-point ``planner/plan`` with the same
stamp and a ``planner/status`` whose solve time is 0, from one node with no parameter services,
no other subscriptions and no planning. Whatever latency this relay shows is what rclpy, Fast DDS
and the machine cost for the two hops; the planner node cannot be faster than it.
Run as ``python -m plannetx_ros.commands._relay`` in the benchmark's ROS domain.
"""
from __future__ import annotations

import sys
import time
from typing import Any, Optional

import numpy as np


def main(argv: Optional[list[str]] = None) -> int:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.node import Node
    from trajectory_msgs.msg import JointTrajectory

    import msg_adapters as ma
    from msg_adapters.topics import CONTROLS, EGO_STATE, NAMESPACE, PLAN, PLANNER_STATUS, interface_qos

    from ..core.config import OcpConfig
    from ..core.types import Plan, PlanStatus

    rclpy.init(args=argv)
    node = Node("relay", namespace=NAMESPACE, start_parameter_services=False)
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
        pub_status.publish(ma.status_to_msg(plan.status, stamp, "relay",
                                            {"event": "plan", "latency_s": time.monotonic() - t0}))

    node.create_subscription(JointTrajectory, EGO_STATE, on_ego, qos)
    executor = SingleThreadedExecutor()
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
