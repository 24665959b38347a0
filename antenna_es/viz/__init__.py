"""The run's 3D scene and its Foxglove messages, without rclpy (the nodes ``foxglove_server`` and
``scene_markers`` wire them to ROS): :mod:`antenna_es.viz.scene` (geometry, numpy only) and
:mod:`antenna_es.viz.foxglove_scene` (foxglove-sdk messages)."""
