"""``bag_recorder``: record topics to a rosbag2 bag (MCAP storage), like ``ros2 bag record``.

Parameters (all read-only):
  output (string, required)     bag directory to create; must not exist
  topics (string[], [])         topics to record; empty = every topic, including ones
                                that appear later (the graph is polled at 2 Hz)
  custom_data (string, '{}')    JSON object str -> str stored in metadata custom_data; quote
                                it as a YAML string: -p custom_data:='{"scenario": "paper"}'
  qos_depth (int, 10000)        subscription history depth (keep_last) per topic: what
                                the recorder can fall behind by before it loses messages
  flush_period (double, 1.0 s)  finish the open chunk at least this often, bounding
                                what a crash can lose (0: only when chunks fill)
  chunk_size (int, 786432 B)    MCAP chunk size (rosbag2's default)

Each topic is subscribed (raw CDR) when a publisher appears, with reliable /
transient_local QoS when every publisher offers it.  Under traffic the main loop
drains every subscription's queue in batches every POLL_PERIOD (no executor round
per message), so it keeps up with tens of thousands of messages/s; the queues
(``qos_depth`` each) absorb bursts and bound memory.  Log time is the receive
time, publish time the sender's source timestamp (system clock, ns).  SIGINT
and SIGTERM drain what has arrived, finish the bag, log one line per topic
with its count and exit 0.  Bad parameters: one ``error:`` line, exit 2.
"""
from __future__ import annotations

import json
import os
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
from antenna_es.nodes.rclpy_private import raw_taker

DISCOVERY_PERIOD = 0.5      # s
DRAIN_QUIET = 0.25          # s without a message ends the drain at shutdown
DRAIN_MAX = 5.0             # s at most spent draining
TAKE_BATCH = 256            # messages taken from one queue before moving to the next
TAKE_BUDGET = 0.05          # s of taking before the executor gets a turn (timers, discovery)
POLL_PERIOD = 0.002         # s between drains while messages flow (a batch builds up in the queues)
SPIN_PERIOD = 0.05          # s: under traffic the executor (timers, discovery, services) runs this often
IDLE_WAIT = 0.1             # s: without traffic, block in the executor at most this long
#: Fast DDS caps every reader's history at resourceLimitsQos.max_samples (5000 by default),
#: whatever the keep_last depth; the recorder lifts that cap (up to the qos_depth maximum)
#: with a default data_reader profile, unless the user brings their own Fast DDS profiles.
MAX_DEPTH = 1_000_000
_READER_PROFILE = f"""<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_reader profile_name="antenna_es_bag_recorder" is_default_profile="true">
    <topic>
      <resourceLimitsQos>
        <max_samples>{MAX_DEPTH}</max_samples>
        <max_samples_per_instance>{MAX_DEPTH}</max_samples_per_instance>
      </resourceLimitsQos>
    </topic>
  </data_reader>
</profiles>
"""
_PROFILE_VARS = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')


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
        self.declare_parameter('qos_depth', 10000, ParameterDescriptor(
            description='subscription history depth (keep_last), per topic', **ro,
            integer_range=[IntegerRange(from_value=1, to_value=MAX_DEPTH, step=1)]))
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
        self.taken = 0                          # messages taken so far, all topics
        self._subs: dict[str, Any] = {}
        self._writers: dict[str, Callable[[bytes, int, int], None]] = {}
        self._takers: dict[str, Callable[[int], int]] = {}
        self._warned: set[str] = set()
        self.failure: BaseException | None = None
        self.discover()
        self.create_timer(DISCOVERY_PERIOD, self.discover)
        if flush_period > 0:
            self.create_timer(flush_period, self.writer.flush)
        what = ', '.join(sorted(self.wanted)) if self.wanted else 'all topics (including new ones)'
        self.get_logger().info(f'recording {what} to {self.writer.path}')

    def _callback(self, topic: str) -> Callable[[bytes, dict[str, Any]], None]:
        """The executor hands over one message; then every queue is drained (see :meth:`take_all`)."""
        def on_message(data: bytes, info: dict[str, Any]) -> None:
            recv = info.get('received_timestamp') or time.time_ns()
            self._writers[topic](data, recv, info.get('source_timestamp') or recv)
            self.received[topic] += 1
            self.taken += 1
            self.take_all()
        return on_message

    def _taker(self, topic: str, sub: Any) -> Callable[[int], int]:
        """``take(limit)``: take up to ``limit`` pending messages of ``topic`` straight from the
        subscription (no executor round per message) and write them; returns how many."""
        take_one = raw_taker(sub)
        write = self._writers[topic]
        received = self.received
        time_ns = time.time_ns

        def take(limit: int) -> int:
            n = 0
            while n < limit and take_one is not None:
                taken = take_one()
                if taken is None:
                    break
                data, info = taken
                recv = info.get('received_timestamp') or time_ns()
                write(data, recv, info.get('source_timestamp') or recv)
                n += 1
            received[topic] += n
            return n
        return take

    def take_all(self) -> int:
        """Take what is pending on every subscription, round robin in batches of
        TAKE_BATCH, until all queues are empty or TAKE_BUDGET s passed (so timers and
        discovery still run under sustained load); returns the number taken."""
        total = 0
        deadline = time.monotonic() + TAKE_BUDGET
        takers = list(self._takers.values())
        while True:
            n = 0
            for take in takers:
                n += take(TAKE_BATCH)
            total += n
            if n == 0 or time.monotonic() > deadline:
                self.taken += total
                return total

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
        self._writers[topic] = self.writer.message_writer(topic)
        sub = self.create_subscription(msg_class, topic, self._callback(topic),
                                       adapted_qos(offered, self.depth), raw=True)
        self._subs[topic] = sub
        self._takers[topic] = self._taker(topic, sub)
        self.get_logger().debug(f'subscribed to {topic} [{msgtype}]')

    def finish(self) -> None:
        """Close the bag (summary, metadata.yaml) and log the per-topic counts."""
        self.writer.close()
        for topic in sorted(self.received):
            self.get_logger().info(f'{topic}: {self.received[topic]} messages')
        self.get_logger().info(f'bag {self.writer.path} closed: {self.writer.message_count} messages')


def _spin(executor: SingleThreadedExecutor, node: BagRecorder, stop: list[int]) -> None:
    """Record until ``stop`` fills: drain the queues in batches while messages flow, give the
    executor (timers, discovery, parameter services) a turn every SPIN_PERIOD, and block
    in it when there is no traffic."""
    last_spin = 0.0
    while not stop:
        if node.take_all():
            time.sleep(POLL_PERIOD)
            if time.monotonic() - last_spin < SPIN_PERIOD:
                continue
            executor.spin_once(timeout_sec=0.0)
        else:
            before = node.taken
            executor.spin_once(timeout_sec=IDLE_WAIT)
            if node.taken - before > 1:         # a burst arrived: batch from now on
                time.sleep(POLL_PERIOD)
        last_spin = time.monotonic()


def _drain(executor: SingleThreadedExecutor, node: BagRecorder) -> None:
    """Take what already arrived (ends after DRAIN_QUIET s without a message, or DRAIN_MAX s)."""
    deadline = time.monotonic() + DRAIN_MAX
    quiet_since = time.monotonic()
    last = node.taken
    while time.monotonic() < deadline and time.monotonic() - quiet_since < DRAIN_QUIET:
        if not node.take_all():
            executor.spin_once(timeout_sec=0.05)
        if node.taken != last:
            last = node.taken
            quiet_since = time.monotonic()


def _reader_profile() -> str | None:
    """Write the Fast DDS reader profile and point the environment at it (before rclpy.init);
    None if the user set their own profiles file."""
    import tempfile
    if any(os.environ.get(var) for var in _PROFILE_VARS):
        return None
    fd, path = tempfile.mkstemp(prefix='antenna_es_recorder_', suffix='.xml')
    with os.fdopen(fd, 'w') as fh:
        fh.write(_READER_PROFILE)
    os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = path
    return path


def main(args: list[str] | None = None) -> int:
    profile = _reader_profile()
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:        # unparsable --ros-args (rclpy raises RCLError)
        print(f'error: bad command-line arguments: {str(exc).splitlines()[0]}', file=sys.stderr)
        if profile:
            os.unlink(profile)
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
    finally:
        if profile:
            os.environ.pop('FASTRTPS_DEFAULT_PROFILES_FILE', None)   # read at init; not for children
            os.unlink(profile)
    if profile is None and node.depth > 5000:
        node.get_logger().info(f'using your Fast DDS profiles ({", ".join(v for v in _PROFILE_VARS if os.environ.get(v))}); '
                               f'their data_reader resourceLimitsQos.max_samples (Fast DDS default 5000) '
                               f'caps qos_depth {node.depth}')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    code = 0
    try:
        _spin(executor, node, stop)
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
