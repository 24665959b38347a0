"""antenna_es: extremum-seeking antenna pointing as a ROS 2 SIL node graph.

Layers (dependencies point downwards only): ``core`` (numpy/scipy, no rclpy),
``nodes`` (thin rclpy adapters), ``bag`` (rosbag2/MCAP), ``analysis``, ``cli``.
"""
__version__ = '0.1.0'
