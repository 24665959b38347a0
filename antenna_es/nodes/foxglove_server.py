"""``foxglove_server``: the running graph on a Foxglove WebSocket server (foxglove-sdk).

Serves, on ``ws://<host>:<port>`` (127.0.0.1:8765 by default; subprotocol
``foxglove.sdk.v1``):

* the ROS topics as they are on the wire (``cdr`` messages, ``ros2msg`` schemas,
  as foxglove_bridge does): ``/received_power``, ``/joint_states``,
  ``/effort_controller/commands``, ``/signal_source/direction``,
  ``/es_controller/mode`` (transient local; absent until a controller offers
  it) and ``/diagnostics``;
* ``/antenna_es/pointing_error`` (geometry_msgs/Vector3Stamped: x rad, y deg,
  z beamwidths, from the joint states and the source direction; the same topic
  as scene_markers records in bags) and ``/antenna_es/scene``
  (foxglove.SceneUpdate: dish, boresight, beam cone of θ3dB, source direction);
* the parameters of ``parameter_node`` (es_controller) in Foxglove's parameter
  panel, read and set through that node's parameter services, so a value it
  refuses changes nothing and its reason comes back as an error status.

The scene and the conversions are :mod:`antenna_es.viz` (no rclpy); this node
only wires topics and services.  Names are remappable (``--ros-args -r``).
"""
from __future__ import annotations

import math
import sys
import threading
import time
from typing import Any

import foxglove
from diagnostic_msgs.msg import DiagnosticArray
from foxglove import Channel, Schema, StatusLevel
from foxglove.channels import SceneUpdateChannel
from foxglove.websocket import Capability, ServerListener
from geometry_msgs.msg import Vector3Stamped
from rcl_interfaces.msg import ParameterEvent
from rcl_interfaces.srv import GetParameters, ListParameters, SetParameters
from rclpy.parameter import Parameter as RosParameter
from rclpy.parameter import parameter_value_to_python
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, String

from antenna_es.bag.schemas import full_msg_definition
from antenna_es.errors import ConfigError
from antenna_es.nodes.params import ParamNode, ParamSet
from antenna_es.nodes.runtime import NodeError, Stopper, exit_process, run_node
from antenna_es.nodes.specs import FOXGLOVE_SERVER as PARAMS
from antenna_es.nodes.wire import joint_values
from antenna_es.viz.foxglove_scene import scene_update, to_foxglove
from antenna_es.viz.scene import error_fields, pointing_error, scene

#: best effort: a slow WebSocket client never holds back a publisher (no acknowledgements to wait for)
STREAM_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
#: the latched topics: the current value at once
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: topic: (type, QoS) of every ROS topic served as it is
TOPICS = {
    '/received_power': (Float64, STREAM_QOS),
    '/joint_states': (JointState, STREAM_QOS),
    '/effort_controller/commands': (Float64MultiArray, STREAM_QOS),
    '/signal_source/direction': (Vector3Stamped, LATCHED_QOS),
    '/es_controller/mode': (String, LATCHED_QOS),
    '/diagnostics': (DiagnosticArray, QoSProfile(depth=50)),
}
ERROR_TOPIC = '/antenna_es/pointing_error'
SCENE_TOPIC = '/antenna_es/scene'


def _msgtype(cls: type) -> str:
    return f'{cls.__module__.split(".")[0]}/msg/{cls.__name__}'


def _ros_channel(topic: str, cls: type) -> Channel:
    """A channel of CDR messages of ROS type ``cls``, its schema the ros2msg text rosbag2 stores."""
    msgtype = _msgtype(cls)
    schema = Schema(name=msgtype, encoding='ros2msg', data=full_msg_definition(msgtype).encode())
    return Channel(topic, message_encoding='cdr', schema=schema)


class ParameterBridge(ServerListener):
    """Foxglove's parameter requests as calls of a node's parameter services (the SDK calls these
    methods on its own threads; the node's executor completes the service futures), and the replay of
    latched topics to new subscribers."""

    def __init__(self, node: 'FoxgloveServer', target: str, timeout: float) -> None:
        self.node = node
        self.target = target.strip('/')
        self.prefix = f'/{self.target}.'
        self.timeout = timeout
        base = f'/{self.target}'
        self.list_client = node.create_client(ListParameters, f'{base}/list_parameters')
        self.get_client = node.create_client(GetParameters, f'{base}/get_parameters')
        self.set_client = node.create_client(SetParameters, f'{base}/set_parameters')
        self.server: Any = None

    def _call(self, client: Any, request: Any) -> Any:
        if not client.service_is_ready():
            raise NodeError(f'{client.srv_name} is not available (is {self.target} running?)')
        done = threading.Event()
        future = client.call_async(request)
        future.add_done_callback(lambda _f: done.set())
        if not done.wait(self.timeout):
            client.remove_pending_request(future)
            raise NodeError(f'{client.srv_name} did not answer within {self.timeout:g} s')
        return future.result()

    def _ros_names(self, names: list[str]) -> list[str]:
        if not names:                            # the panel asks for all
            return sorted(self._call(self.list_client, ListParameters.Request()).result.names)
        return [n[len(self.prefix):] for n in names if n.startswith(self.prefix)]

    def _get(self, ros_names: list[str]) -> list[foxglove.Parameter]:
        if not ros_names:
            return []
        answer = self._call(self.get_client, GetParameters.Request(names=ros_names))
        out = []
        for name, value in zip(ros_names, answer.values):
            native = parameter_value_to_python(value)
            if native is None:                   # not set (or unknown): nothing to show
                continue
            if hasattr(native, 'tolist'):
                native = native.tolist()
            out.append(to_foxglove(self.prefix + name, native))
        return out

    def _status(self, text: str, level: Any = StatusLevel.Error) -> None:
        """Log ``text`` and show it in every client's status bar."""
        if level == StatusLevel.Error:             # (rclpy wants one severity per call site)
            self.node.get_logger().warning(text)
        else:
            self.node.get_logger().info(text)
        if self.server is not None:
            self.server.publish_status(text, level)

    # -- ServerListener -----------------------------------------------------
    def on_get_parameters(self, client: Any, param_names: list[str], request_id: str | None = None) -> list:
        try:
            return self._get(self._ros_names(list(param_names)))
        except NodeError as exc:
            self._status(f'parameters of {self.target}: {exc}')
            return []

    def on_set_parameters(self, client: Any, parameters: list, request_id: str | None = None) -> list:
        names: list[str] = []
        try:
            for p in parameters:
                if not p.name.startswith(self.prefix):
                    self._status(f'parameter {p.name!r}: this server sets the parameters of {self.target} only '
                                 f'(names {self.prefix}...)')
                    continue
                name, value = p.name[len(self.prefix):], p.get_value()
                names.append(name)
                if value is None:
                    self._status(f'{self.target}: parameter {name!r} cannot be unset from here')
                    continue
                ros = RosParameter(name, value=value).to_parameter_msg()
                result = self._call(self.set_client, SetParameters.Request(parameters=[ros])).results[0]
                if result.successful:
                    self._status(f'{self.target}: {name} = {value!r}', StatusLevel.Info)
                else:
                    self._status(f'{self.target} refused {name} = {value!r}: {result.reason}')
            return self._get(names)              # the values now in force, changed or not
        except (NodeError, TypeError) as exc:
            self._status(f'setting parameters of {self.target}: {exc}')
            return []

    def on_subscribe(self, client: Any, channel: Any) -> None:
        """A latched topic's last message goes to a new subscriber at once, as transient local does."""
        self.node.replay_latched(channel.topic)

    def on_parameter_event(self, event: ParameterEvent) -> None:
        """A change made elsewhere (antenna-es param, ros2 param): pushed to the panel too."""
        if event.node.strip('/') != self.target or self.server is None:
            return
        changed = []
        for p in list(event.new_parameters) + list(event.changed_parameters):
            native = parameter_value_to_python(p.value)
            if native is not None:
                changed.append(to_foxglove(self.prefix + p.name, native.tolist() if hasattr(native, 'tolist')
                                           else native))
        if changed:
            self.server.publish_parameter_values(changed)


class FoxgloveServer(ParamNode):
    def __init__(self, stopper: Stopper) -> None:
        super().__init__('foxglove_server')
        self.params = ParamSet(self, PARAMS)
        v = self.params.values
        self.joints = list(v['joints'])
        self.beamwidth = float(v['beamwidth'])
        self.source: list[float] | None = None
        self._scene_every = 1.0 / v['scene_rate_hz']
        self._error_every = 1.0 / v['error_rate_hz']
        self._next_scene = self._next_error = 0.0
        self.channels: dict[str, Channel] = {}
        self.latched: dict[str, bytes] = {}       # the last message of each transient-local topic
        for topic, (cls, _qos) in TOPICS.items():
            self.channels[topic] = _ros_channel(topic, cls)
        self.error_channel = _ros_channel(ERROR_TOPIC, Vector3Stamped)
        self.scene_channel = SceneUpdateChannel(SCENE_TOPIC)
        self.bridge = ParameterBridge(self, v['parameter_node'], v['service_timeout'])
        try:
            self.server = foxglove.start_server(name='antenna_es', host=v['host'], port=v['port'],
                                                capabilities=[Capability.Parameters],
                                                server_listener=self.bridge)
        except Exception as exc:             # the SDK's error for a busy port or a bad address
            raise ConfigError(f'foxglove_server cannot serve on {v["host"]}:{v["port"]}: {exc}; it needs a free '
                              f'port (-p port:=N, 0: any free one) on an address of this machine '
                              f'(-p host:=..., default 127.0.0.1)') from None
        self.bridge.server = self.server
        self.subs = []
        for topic, (cls, qos) in TOPICS.items():
            self.subs.append(self.create_subscription(cls, topic, self._forwarder(topic), qos, raw=True))
        self.subs.append(self.create_subscription(ParameterEvent, '/parameter_events',
                                                  self.bridge.on_parameter_event, 100))
        self.get_logger().info(f'serving on ws://{v["host"]}:{self.server.port} (Foxglove: Open connection, '
                               f'Foxglove WebSocket); parameters of /{self.bridge.target}')

    def _forwarder(self, topic: str):
        channel = self.channels[topic]
        extra = {'/joint_states': self._on_joint_state, '/signal_source/direction': self._on_direction}.get(topic)

        latched = TOPICS[topic][1].durability == DurabilityPolicy.TRANSIENT_LOCAL

        def forward(raw: bytes) -> None:
            channel.log(raw)
            if latched:
                self.latched[topic] = raw
            if extra is not None:
                extra(raw)
        return forward

    def replay_latched(self, topic: str) -> None:
        raw = self.latched.get(topic)
        if raw is not None:
            self.channels[topic].log(raw)

    def _on_direction(self, raw: bytes) -> None:
        v = deserialize_message(raw, Vector3Stamped).vector
        if all(math.isfinite(x) for x in (v.x, v.y, v.z)) and (v.x, v.y, v.z) != (0.0, 0.0, 0.0):
            self.source = [v.x, v.y, v.z]

    def _on_joint_state(self, raw: bytes) -> None:
        now = time.monotonic()                 # the rates are of wall time: what a viewer can take
        want_error, want_scene = now >= self._next_error, now >= self._next_scene
        if not (want_error or want_scene):
            return
        msg = deserialize_message(raw, JointState)
        values = joint_values(msg, self.joints)
        if values is None or not all(math.isfinite(x) for x in values[0]):
            self.get_logger().warning(f'/joint_states lacks joints {self.joints}', throttle_duration_sec=5.0)
            return
        stamp = msg.header.stamp
        if want_error and self.source is not None:
            self._next_error = now + self._error_every
            out = Vector3Stamped()
            out.header.stamp = stamp
            out.vector.x, out.vector.y, out.vector.z = error_fields(pointing_error(values[0], self.source),
                                                                    self.beamwidth)
            self.error_channel.log(serialize_message(out))
        if want_scene:
            self._next_scene = now + self._scene_every
            self.scene_channel.log(scene_update(scene(values[0], self.source, self.beamwidth), stamp.sec,
                                                stamp.nanosec))

    def on_exit(self) -> None:
        self.server.stop()


def main(args: list[str] | None = None) -> None:
    exit_process(run_node(FoxgloveServer, args))


if __name__ == '__main__':
    sys.exit(main())
