"""QoS profiles of the antenna_es topics (docs/nodes.md lists which topic uses which)."""
from __future__ import annotations

from typing import Any

import yaml
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = ['LATCHED_QOS', 'LOCKSTEP_QOS', 'SENSOR_QOS', 'adapted_qos', 'qos_from_offered', 'qos_to_dict']

#: The lockstep round trip and the sample-rate data: reliable, and deep enough (0.4 s at 2500 msg/s)
#: that a recorder falling briefly behind loses nothing.
LOCKSTEP_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                          reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
#: Slow state a late joiner needs at once (the source direction): latched.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: A sensor stream read at a fixed rate (the timer controller's power input): best effort, so reliable
#: publishers and best-effort ones (rclpy's qos_profile_sensor_data, the usual choice of a receiver
#: driver) both match; as deep as LOCKSTEP_QOS, so a loop briefly behind still counts every sample.
SENSOR_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                        reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)


def qos_to_dict(qos: QoSProfile) -> dict[str, Any]:
    """An rclpy QoS profile in the layout rosbag2 writes (policy names, durations in ns)."""
    return {'history': qos.history.name.lower(), 'depth': int(qos.depth),
            'reliability': qos.reliability.name.lower(), 'durability': qos.durability.name.lower(),
            'deadline': int(qos.deadline.nanoseconds), 'lifespan': int(qos.lifespan.nanoseconds),
            'liveliness': qos.liveliness.name.lower(),
            'liveliness_lease_duration': int(qos.liveliness_lease_duration.nanoseconds),
            'avoid_ros_namespace_conventions': bool(qos.avoid_ros_namespace_conventions)}


def adapted_qos(offered: list[QoSProfile], depth: int) -> QoSProfile:
    """Subscription QoS that matches every offer: reliable / transient_local only if all offer it."""
    reliable = bool(offered) and all(q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
    latched = bool(offered) and all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def qos_from_offered(text: str) -> QoSProfile:
    """An rclpy QoSProfile matching the recorded offered QoS (YAML list, rosbag2 v9 layout)."""
    try:
        profiles = yaml.safe_load(text) if text else []
    except yaml.YAMLError:
        profiles = []
    profiles = [p for p in profiles or [] if isinstance(p, dict)]
    reliable = all(str(p.get('reliability', 'reliable')).lower() != 'best_effort' for p in profiles)
    transient = bool(profiles) and all(str(p.get('durability', '')).lower() == 'transient_local'
                                       for p in profiles)
    depth = max([10] + [int(p.get('depth', 0) or 0) for p in profiles])
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if transient else DurabilityPolicy.VOLATILE)
