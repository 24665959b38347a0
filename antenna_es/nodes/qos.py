"""QoS profiles of the antenna_es topics (docs/nodes.md lists which topic uses which)."""
from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = ['LATCHED_QOS', 'LOCKSTEP_QOS']

#: The lockstep round trip and the sample-rate data: reliable, and deep enough (0.4 s at 2500 msg/s)
#: that a recorder falling briefly behind loses nothing.
LOCKSTEP_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                          reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
#: Slow state a late joiner needs at once (the source direction): latched.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
