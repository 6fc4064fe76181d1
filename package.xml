<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>plannetx_ros</name>
  <version>0.1.0</version>
  <description>
    PlanNetX (Hoffmann et al., L4DC 2024) for ROS 2 Jazzy: a globally optimal longitudinal MPC and
    learned PlanNetX planners on one topic interface, a scenario player and an MCAP logger.
    pip-only dependencies (not rosdep keys): torch==2.13.0 (CPU), casadi, mcap, mcap-ros2-support,
    rosbags; see requirements.txt.
  </description>
  <maintainer email="dev@plannetx.invalid">plannetx_ros developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
