"""ROS 2 launch file for a real ROS 2 Jazzy install: the three nodes in the namespace ``/plannetx``.

    ros2 launch plannetx_ros plannetx.launch.py [scenario:=cut_in_1] [planner:=mpc] [mode:=lockstep]
                                                [bag:=run1] [exit_on_done:=true]

Each node takes ``params/ocp.yaml`` and its own ``params/<node>.yaml`` from the package's share
folder, then the launch arguments. ``bag:=`` (empty, the default) starts no logger. The same set-up
without the ROS CLI is ``plannetx-ros launch``.
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node

from launch import LaunchDescription

NAMESPACE = "/plannetx"   # msg_adapters.topics.NAMESPACE (the launch file runs without the package's Python)


def generate_launch_description() -> LaunchDescription:
    params = os.path.join(get_package_share_directory("plannetx_ros"), "params")
    ocp = os.path.join(params, "ocp.yaml")
    arg = LaunchConfiguration
    args = [
        DeclareLaunchArgument("scenario", default_value="braking", description="<kind> or <kind>_<seed>"),
        DeclareLaunchArgument("planner", default_value="mpc", description="initial backend"),
        DeclareLaunchArgument("mode", default_value="lockstep", description="lockstep | realtime"),
        DeclareLaunchArgument("bag", default_value="", description="bag folder to record (empty: no logger)"),
        DeclareLaunchArgument("exit_on_done", default_value="true", description="the player exits after the scenario"),
    ]
    with_bag = PythonExpression(["'", arg("bag"), "' != ''"])
    nodes = [
        Node(package="plannetx_ros", executable="mcap_logger", name="mcap_logger", namespace=NAMESPACE,
             parameters=[ocp, os.path.join(params, "mcap_logger.yaml"), {"output": arg("bag")}],
             condition=IfCondition(with_bag), output="screen"),
        Node(package="plannetx_ros", executable="planner", name="planner", namespace=NAMESPACE,
             parameters=[ocp, os.path.join(params, "planner.yaml"), {"planner": arg("planner")}], output="screen"),
        Node(package="plannetx_ros", executable="scenario_player", name="scenario_player", namespace=NAMESPACE,
             parameters=[ocp, os.path.join(params, "scenario_player.yaml"),
                         {"scenario": arg("scenario"), "mode": arg("mode"),
                          "exit_on_done": PythonExpression(["'", arg("exit_on_done"), "'.lower() == 'true'"]),
                          "wait_for_logger": with_bag,
                          "wait_for_subscribers": PythonExpression(["2 if '", arg("bag"), "' else 1"])}],
             output="screen"),
    ]
    return LaunchDescription(args + nodes)
