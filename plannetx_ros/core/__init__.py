"""ROS-free core: OCP configuration, dynamics, planners, learning, scenarios, simulation.

Nothing in this package imports rclpy, ROS message modules, rosbags or mcap (a test enforces it).
"""
