"""rclpy nodes: one thin adapter per executable (see setup.py NODES)."""
