"""QoS profiles of the antenna_es topics (docs/nodes.md lists which topic uses which)."""
from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = ['LATCHED_QOS', 'LOCKSTEP_QOS', 'SENSOR_QOS']

#: The lockstep round trip and the sample-rate data: reliable, and deep enough (0.4 s at 2500 msg/s)
#: that a recorder falling briefly behind loses nothing.
LOCKSTEP_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                          reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
#: Slow state a late joiner needs at once (the source direction): latched.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: A sensor stream read at a fixed rate (the timer controller's power input): best effort, so reliable
#: publishers and best-effort ones (rclpy's qos_profile_sensor_data, the usual choice of a receiver
#: driver) both match; the newest sample is what counts.
SENSOR_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                        reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)
