"""``bag_recorder``: record topics to a rosbag2 bag (MCAP storage), like ``ros2 bag record``.

Parameters (all read-only):
  output (string, required)     bag directory to create; must not exist
  topics (string[], [])         topics to record; empty = every topic, including ones
                                that appear later (the graph is polled at 2 Hz)
  custom_data (string, '{}')    JSON object str -> str stored in metadata custom_data; quote
                                it as a YAML string: -p custom_data:='{"scenario": "paper"}'
  qos_depth (int, 1000)         subscription history depth (keep_last)
  flush_period (double, 1.0 s)  finish the open chunk at least this often, bounding
                                what a crash can lose (0: only when chunks fill)
  chunk_size (int, 786432 B)    MCAP chunk size (rosbag2's default)

Each topic is subscribed (raw CDR) when a publisher appears, with reliable /
transient_local QoS when every publisher offers it.  Log time is the receive
time, publish time the sender's source timestamp (system clock, ns).  SIGINT
and SIGTERM drain what has arrived, finish the bag, log one line per topic
with its count and exit 0.  Bad parameters: one ``error:`` line, exit 2.
"""
from __future__ import annotations

import json
import signal
import sys
import time
from typing import Any, Callable

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.topic_or_service_is_hidden import topic_or_service_is_hidden

from antenna_es.bag.errors import BagError
from antenna_es.bag.writer import DEFAULT_CHUNK_SIZE, BagWriter
from antenna_es.errors import ConfigError

DISCOVERY_PERIOD = 0.5      # s
DRAIN_QUIET = 0.25          # s without a message ends the drain at shutdown
DRAIN_MAX = 5.0             # s at most spent draining


def qos_to_dict(qos: QoSProfile) -> dict[str, Any]:
    """An rclpy QoS profile in the layout rosbag2 writes (policy names, durations in ns)."""
    return {
        'history': qos.history.name.lower(),
        'depth': int(qos.depth),
        'reliability': qos.reliability.name.lower(),
        'durability': qos.durability.name.lower(),
        'deadline': int(qos.deadline.nanoseconds),
        'lifespan': int(qos.lifespan.nanoseconds),
        'liveliness': qos.liveliness.name.lower(),
        'liveliness_lease_duration': int(qos.liveliness_lease_duration.nanoseconds),
        'avoid_ros_namespace_conventions': bool(qos.avoid_ros_namespace_conventions),
    }


def message_class(msgtype: str) -> Any:
    """The Python class of ``pkg/msg/Type`` (ImportError/AttributeError if not installed)."""
    import importlib
    pkg, kind, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{pkg}.{kind}'), name)


def adapted_qos(offered: list[QoSProfile], depth: int) -> QoSProfile:
    """Subscription QoS that matches every offer: reliable / transient_local only if all offer it."""
    reliable = bool(offered) and all(q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
    latched = bool(offered) and all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def parse_custom_data(text: str) -> dict[str, str]:
    """``custom_data`` parameter: a JSON object of strings (``''`` = none)."""
    if not text.strip():
        return {}
    try:
        data = json.loads(text)
    except ValueError as exc:
        raise ConfigError(f"parameter 'custom_data': {text!r} is not JSON ({exc}); "
                          'expected an object of strings, e.g. {"scenario": "paper"}') from None
    if not isinstance(data, dict) or not all(isinstance(k, str) and isinstance(v, str) for k, v in data.items()):
        raise ConfigError(f"parameter 'custom_data': {text!r} must be a JSON object of strings "
                          '(str -> str), e.g. {"scenario": "paper"}')
    return data


class BagRecorder(Node):
    """Subscribes (raw) to the selected topics and writes everything to one bag."""

    def __init__(self) -> None:
        super().__init__('bag_recorder')
        ro = dict(read_only=True)
        self.declare_parameter('output', Parameter.Type.STRING, ParameterDescriptor(
            description='bag directory to create (must not exist)', **ro))
        self.declare_parameter('topics', Parameter.Type.STRING_ARRAY, ParameterDescriptor(
            description='topics to record; empty = all, including topics that appear later', **ro))
        self.declare_parameter('custom_data', '{}', ParameterDescriptor(
            description='JSON object str -> str stored in metadata.yaml custom_data', **ro))
        self.declare_parameter('qos_depth', 1000, ParameterDescriptor(
            description='subscription history depth (keep_last)', **ro,
            integer_range=[IntegerRange(from_value=1, to_value=1_000_000, step=1)]))
        self.declare_parameter('flush_period', 1.0, ParameterDescriptor(
            description='s; finish the open chunk at least this often (0: only when full)', **ro,
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=3600.0, step=0.0)]))
        self.declare_parameter('chunk_size', DEFAULT_CHUNK_SIZE, ParameterDescriptor(
            description='MCAP chunk size, bytes (uncompressed)', **ro,
            integer_range=[IntegerRange(from_value=1024, to_value=1 << 30, step=1)]))

        try:
            output = self.get_parameter('output').value
        except rclpy.exceptions.ParameterUninitializedException:
            output = None
        if not output:
            raise ConfigError("parameter 'output' is required: the bag directory to create "
                              '(e.g. -p output:=bags/run1)')
        try:
            topics = list(self.get_parameter('topics').value or [])
        except rclpy.exceptions.ParameterUninitializedException:
            topics = []
        self.wanted: set[str] | None = {self.resolve_topic_name(t) for t in topics} or None
        custom = parse_custom_data(self.get_parameter('custom_data').value)
        self.depth = int(self.get_parameter('qos_depth').value)
        flush_period = float(self.get_parameter('flush_period').value)
        try:
            self.writer = BagWriter(output, custom_data=custom,
                                    chunk_size=int(self.get_parameter('chunk_size').value)).open()
        except BagError as exc:
            raise ConfigError(f"parameter 'output': {exc}") from None
        self.received: dict[str, int] = {}
        self._subs: dict[str, Any] = {}
        self._warned: set[str] = set()
        self.failure: BaseException | None = None
        self.discover()
        self.create_timer(DISCOVERY_PERIOD, self.discover)
        if flush_period > 0:
            self.create_timer(flush_period, self.writer.flush)
        what = ', '.join(sorted(self.wanted)) if self.wanted else 'all topics (including new ones)'
        self.get_logger().info(f'recording {what} to {self.writer.path}')

    def _callback(self, topic: str) -> Callable[[bytes, dict[str, Any]], None]:
        write = self.writer.write
        received = self.received

        def on_message(data: bytes, info: dict[str, Any]) -> None:
            recv = info.get('received_timestamp') or time.time_ns()
            write(topic, data, recv, info.get('source_timestamp') or recv)
            received[topic] += 1
        return on_message

    def discover(self) -> None:
        """Subscribe to every wanted topic that has a publisher and no subscription yet."""
        for topic, types in self.get_topic_names_and_types():
            if topic in self._subs:
                continue
            if self.wanted is None:
                if topic_or_service_is_hidden(topic):
                    continue
            elif topic not in self.wanted:
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue
            msgtype = types[0]
            if len(types) > 1 and topic not in self._warned:
                self._warned.add(topic)
                self.get_logger().warning(f'{topic} has several types {types}; recording {msgtype}')
            self._subscribe(topic, msgtype, publishers)

    def _subscribe(self, topic: str, msgtype: str, publishers: list[Any]) -> None:
        try:
            msg_class = message_class(msgtype)
        except (AttributeError, ImportError, ValueError):
            if topic not in self._warned:
                self._warned.add(topic)
                self.get_logger().warning(f'{topic}: type {msgtype} is not installed here; not recorded')
            return
        offered = [p.qos_profile for p in publishers]
        digest = str(publishers[0].topic_type_hash)
        try:
            self.writer.add_topic(topic, msgtype, offered_qos_profiles=[qos_to_dict(q) for q in offered],
                                  type_description_hash=None if digest == 'INVALID' else digest)
        except BagError as exc:
            if topic not in self._warned:
                self._warned.add(topic)
                self.get_logger().warning(f'{topic}: {exc}; not recorded')
            return
        self.received[topic] = 0
        self._subs[topic] = self.create_subscription(msg_class, topic, self._callback(topic),
                                                     adapted_qos(offered, self.depth), raw=True)
        self.get_logger().debug(f'subscribed to {topic} [{msgtype}]')

    def finish(self) -> None:
        """Close the bag (summary, metadata.yaml) and log the per-topic counts."""
        self.writer.close()
        for topic in sorted(self.received):
            self.get_logger().info(f'{topic}: {self.received[topic]} messages')
        self.get_logger().info(f'bag {self.writer.path} closed: {self.writer.message_count} messages')


def _drain(executor: SingleThreadedExecutor, node: BagRecorder) -> None:
    """Take what already arrived (ends after DRAIN_QUIET s without a message, or DRAIN_MAX s)."""
    deadline = time.monotonic() + DRAIN_MAX
    quiet_since = time.monotonic()
    last = sum(node.received.values())
    while time.monotonic() < deadline and time.monotonic() - quiet_since < DRAIN_QUIET:
        executor.spin_once(timeout_sec=DRAIN_QUIET)
        total = sum(node.received.values())
        if total != last:
            last = total
            quiet_since = time.monotonic()


def main(args: list[str] | None = None) -> int:
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:        # unparsable --ros-args (rclpy raises RCLError)
        print(f'error: bad command-line arguments: {str(exc).splitlines()[0]}', file=sys.stderr)
        return 2
    stop: list[int] = []

    def on_signal(signum: int, _frame: Any) -> None:
        stop.append(signum)

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    try:
        node = BagRecorder()
    except ConfigError as exc:
        print(f'error: {exc}', file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    code = 0
    try:
        while not stop:
            executor.spin_once(timeout_sec=0.1)
        _drain(executor, node)
    except ExternalShutdownException:
        pass
    except Exception as exc:            # e.g. disk full: keep what was written, say why
        node.get_logger().error(f'recording stopped: {type(exc).__name__}: {exc}')
        code = 1
    finally:
        try:
            node.finish()
        finally:
            executor.shutdown()
            node.destroy_node()
            rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
