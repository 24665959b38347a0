"""Pure numpy/scipy core: plant, power models, ES law, averaged systems, loop.

Nothing in this package imports rclpy (``test/test_core_no_rclpy.py`` checks).
"""
