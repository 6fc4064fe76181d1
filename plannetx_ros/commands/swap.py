"""`plannetx-ros swap NAME`: set the planner node's ``planner`` parameter from another process."""
from __future__ import annotations

import argparse
import os

from msg_adapters.switch import request_switch
from msg_adapters.topics import PLANNER_NODE_FQN


def set_planner(name: str, domain_id: int, node: str = PLANNER_NODE_FQN, timeout: float = 10.0) -> tuple[bool, str]:
    """Ask ``node`` to switch to backend ``name``; returns (accepted, reason). ValueError if not reachable."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    from rclpy.signals import SignalHandlerOptions

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    ctx = Context()
    rclpy.init(context=ctx, domain_id=int(domain_id), signal_handler_options=SignalHandlerOptions.NO)
    try:
        n = rclpy.create_node(f"plannetx_swap_{os.getpid()}", context=ctx, start_parameter_services=False)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(n)
        client = AsyncParameterClient(n, node)
        if not client.wait_for_services(timeout_sec=timeout):
            raise ValueError(f"no parameter services of {node} in ROS domain {domain_id} within {timeout:g} s")
        # the planner builds a backend in the background and asks to retry meanwhile; a lost response
        # is asked again (msg_adapters.switch.request_switch)
        answer = request_switch(lambda: client.set_parameters([Parameter("planner", Parameter.Type.STRING, name)]),
                                lambda fut, s: ex.spin_until_future_complete(fut, timeout_sec=s), timeout, who=node)
        n.destroy_node()
        return answer
    finally:
        rclpy.try_shutdown(context=ctx)


def register(p: argparse.ArgumentParser) -> None:
    p.add_argument("name", help="backend name (see `plannetx-ros planners`)")
    p.add_argument("--domain-id", type=int, default=int(os.environ.get("ROS_DOMAIN_ID", "0")),
                   help="ROS domain of the planner node ($ROS_DOMAIN_ID or 0)")
    p.add_argument("--node", default=PLANNER_NODE_FQN, help="the planner node's full name (default %(default)s)")
    p.add_argument("--timeout", type=float, default=10.0,
                   help="seconds to wait for the node and for a backend being built (default %(default)s)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    ok, reason = set_planner(args.name, args.domain_id, args.node, args.timeout)
    if ok:
        print(f"{args.node}: planner set to {args.name}")
        return 0
    print(f"{args.node}: rejected planner {args.name!r}: {reason}")
    return 1
