"""``scene_markers``: the 3D scene as visualization_msgs/MarkerArray on ``/antenna_es/markers``, for bags.

One MarkerArray (namespace ``antenna_es``, frame ``base``) for the first joint
state at or after every multiple of 1/``rate_hz`` of joint-state time (sim time
in a SIL run, 10 Hz by default), stamped with that joint state's stamp: the
dish (CYLINDER), its boresight (ARROW), the beam cone of θ3dB (TRIANGLE_LIST)
and, once ``/signal_source/direction`` is known, the source direction (ARROW);
then also the pointing error on ``/antenna_es/pointing_error``
(geometry_msgs/Vector3Stamped: x rad, y deg, z beamwidths θ3dB, same stamp), so
the Foxglove layout plots it from a bag as from the live server.  The geometry
is :func:`antenna_es.viz.scene.scene`, the live server's too.

Joint states are taken in batches straight from the subscription (as the
recorder takes them) and only the chosen ones are deserialized, so following
a 500 Hz lockstep plant costs microseconds a sample.  The subscription
is reliable: a lockstep run's markers depend on the joint states only.
"""
from __future__ import annotations

import math
import struct
import sys
import time
from typing import Any

from geometry_msgs.msg import Point, Vector3Stamped
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from antenna_es.nodes.params import ParamNode, ParamSet
from antenna_es.nodes.rclpy_private import raw_taker
from antenna_es.nodes.runtime import Stopper, exit_process, run_node
from antenna_es.nodes.specs import SCENE_MARKERS as PARAMS
from antenna_es.nodes.wire import joint_values
from antenna_es.viz.scene import FRAME, Part, SceneStyle, cone_triangles, error_fields, scene

TOPIC = '/antenna_es/markers'
ERROR_TOPIC = '/antenna_es/pointing_error'
NAMESPACE = 'antenna_es'
#: joint states: reliable, deep enough for a POLL_PERIOD of a fast lockstep plant
JOINT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE)
SOURCE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)
MARKER_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE)
POLL_PERIOD = 0.01           # s between batches (a 5000 samples/s lockstep plant: 50 a batch, depth 1000)
SPIN_PERIOD = 0.05           # s between executor turns
IDLE_WAIT = 0.1              # s: public rclpy API, the longest executor wait
DRAIN_QUIET = 0.1            # s without a joint state ends the drain at shutdown
ACK_TIMEOUT = 2.0            # s at most waiting at exit for the readers to acknowledge the last markers
_STAMP = struct.Struct('<iI')   # header.stamp (sec, nanosec) after the 4-byte CDR encapsulation
_EPS = 1e-6                  # s: a stamp this close below a marker time counts as at it (rounded stamps)


def _marker(marker_id: int, kind: int, part: Part) -> Marker:
    m = Marker(ns=NAMESPACE, id=marker_id, type=kind, action=Marker.ADD, frame_locked=False)
    m.header.frame_id = FRAME
    r, g, b, a = part.color
    m.color = ColorRGBA(r=r, g=g, b=b, a=a)
    return m


def _place(m: Marker, part: Part) -> None:
    p, q = m.pose.position, m.pose.orientation
    p.x, p.y, p.z = part.position
    q.x, q.y, q.z, q.w = part.orientation


class SceneMarkers(ParamNode):
    def __init__(self, stopper: Stopper) -> None:
        super().__init__('scene_markers')
        self.params = ParamSet(self, PARAMS)
        v = self.params.values
        self.joints = list(v['joints'])
        self.beamwidth = float(v['beamwidth'])
        self.period = 1.0 / v['rate_hz']
        self.style = SceneStyle()
        self.next_t = -math.inf
        self.source: list[float] | None = None
        self.published = 0
        self._markers: dict[str, Marker] = {}
        self.pub = self.create_publisher(MarkerArray, TOPIC, MARKER_QOS)
        self.error_pub = self.create_publisher(Vector3Stamped, ERROR_TOPIC, MARKER_QOS)
        self.create_subscription(Vector3Stamped, '/signal_source/direction', self._on_direction, SOURCE_QOS)
        self.joint_sub = self.create_subscription(JointState, '/joint_states', self._on_joint_raw, JOINT_QOS, raw=True)
        self._take = raw_taker(self.joint_sub)
        self.get_logger().info(f'markers on {TOPIC} at {v["rate_hz"]:g} Hz of joint-state time, '
                               f'beam cone θ3dB = {self.beamwidth:g} rad')

    def _on_direction(self, msg: Vector3Stamped) -> None:
        v = msg.vector
        if all(math.isfinite(x) for x in (v.x, v.y, v.z)) and (v.x, v.y, v.z) != (0.0, 0.0, 0.0):
            self.source = [v.x, v.y, v.z]

    def _on_joint_raw(self, raw: bytes, _info: Any = None) -> None:
        sec, nsec = _STAMP.unpack_from(raw, 4)
        t = sec + nsec * 1e-9
        if t < self.next_t - _EPS:
            return
        self.next_t = (math.floor(t / self.period + _EPS) + 1) * self.period
        values = joint_values(deserialize_message(raw, JointState), self.joints)
        if values is None or not all(math.isfinite(x) for x in values[0]):
            self.get_logger().warning(f'/joint_states lacks joints {self.joints}', throttle_duration_sec=5.0)
            return
        self._publish(values[0], sec, nsec)

    def _marker_for(self, part: Part) -> Marker:
        """The Marker of a part: built once (the cone's triangles with it), then only re-posed."""
        m = self._markers.get(part.name)
        if m is None:
            ids = {'dish': 0, 'boresight': 1, 'beam_cone': 2, 'source': 3}
            if part.name == 'dish':
                m = _marker(ids[part.name], Marker.CYLINDER, part)
                m.scale.x, m.scale.y, m.scale.z = part.size
            elif part.name == 'beam_cone':
                m = _marker(ids[part.name], Marker.TRIANGLE_LIST, part)
                m.scale.x = m.scale.y = m.scale.z = 1.0
                m.points = [Point(x=x, y=y, z=z) for x, y, z in
                            cone_triangles(0.5 * self.beamwidth, self.style.cone_length)]
            else:                                # arrows: scale = length, shaft and head diameter
                m = _marker(ids[part.name], Marker.ARROW, part)
                m.scale.x, m.scale.y, m.scale.z = part.size[0], part.size[1], 3 * part.size[1]
            self._markers[part.name] = m
        return m

    def _publish(self, theta: list[float], sec: int, nsec: int) -> None:
        s = scene(theta, self.source, self.beamwidth, self.style)
        out = MarkerArray()
        for part in s.parts:
            m = self._marker_for(part)
            _place(m, part)
            m.header.stamp.sec, m.header.stamp.nanosec = sec, nsec
            out.markers.append(m)
        self.pub.publish(out)
        self.published += 1
        if self.source is not None:
            err = Vector3Stamped()
            err.header.stamp.sec, err.header.stamp.nanosec = sec, nsec
            err.vector.x, err.vector.y, err.vector.z = error_fields(s.pointing_error, self.beamwidth)
            self.error_pub.publish(err)

    def take_all(self) -> int:
        if self._take is None:
            return 0
        return self._take(100000, self._on_joint_raw)

    def run(self, executor: Any, stopper: Stopper) -> None:
        """Take the joint states in batches every POLL_PERIOD of wall time, and give the executor
        (the direction, parameter services, discovery) a turn every SPIN_PERIOD.  Blocking in the
        executor instead would wake it for each joint state: an executor round per sample cost
        ~400 µs of CPU.  On the public rclpy API the executor delivers every joint state."""
        if self._take is None:
            while not stopper.stopped:
                executor.spin_once(timeout_sec=IDLE_WAIT)
            return
        last_spin = 0.0
        while not stopper.stopped:
            self.take_all()
            now = time.monotonic()
            if now - last_spin >= SPIN_PERIOD:
                executor.spin_once(timeout_sec=0.0)
                last_spin = now
            time.sleep(POLL_PERIOD)
        quiet_since = time.monotonic()
        while time.monotonic() - quiet_since < DRAIN_QUIET:      # what already arrived
            if self.take_all():
                quiet_since = time.monotonic()
            time.sleep(POLL_PERIOD)

    def on_exit(self) -> None:
        for pub in (self.pub, self.error_pub):           # the recorder has the last ones
            pub.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT))
        self.get_logger().info(f'{self.published} marker arrays published')


def main(args: list[str] | None = None) -> None:
    exit_process(run_node(SceneMarkers, args))


if __name__ == '__main__':
    sys.exit(main())
