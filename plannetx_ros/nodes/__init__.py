"""Thin rclpy nodes: ``scenario_player``, ``planner``, ``mcap_logger`` (namespace ``/plannetx``)."""
