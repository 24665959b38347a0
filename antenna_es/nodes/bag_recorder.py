"""``bag_recorder``: record topics to a rosbag2 bag (MCAP storage), like ``ros2 bag record``.

Parameters: :data:`PARAMS` (all read-only; docs/bags.md).  Each topic is subscribed (raw
CDR) when a publisher appears, with reliable / transient_local QoS when every publisher
offers it.  Under traffic the loop takes every subscription's queue in batches every
POLL_PERIOD (no executor round per message); the queues (``qos_depth`` each) absorb
bursts.  Log time is the receive time, publish time the sender's source timestamp (ns).
SIGINT/SIGTERM: take what has arrived, close the bag, log one line per topic with its
count, exit 0.  Bad parameters: one ``error:`` line, exit 2.  A failure while recording
(e.g. a full disk): what was written is kept, one error line, exit 1.
"""
from __future__ import annotations

import os
import sys
import tempfile
import time
from typing import Any, Callable

from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.topic_or_service_is_hidden import topic_or_service_is_hidden

from antenna_es.bag.errors import BagError
from antenna_es.bag.writer import BagWriter
from antenna_es.errors import ConfigError
from antenna_es.nodes.params import ParamNode, ParamSet
from antenna_es.nodes.qos import adapted_qos, qos_to_dict
from antenna_es.nodes.rclpy_private import raw_taker
from antenna_es.nodes.runtime import NodeError, Stopper, exit_process, run_node
from antenna_es.nodes.specs import BAG_RECORDER as PARAMS
from antenna_es.nodes.specs import MAX_DEPTH, parse_custom_data, recorder_check
from antenna_es.nodes.wire import message_class

DISCOVERY_PERIOD = 0.5      # s
DRAIN_QUIET = 0.1           # s without a message ends the drain at shutdown (the publishers had their acks)
DRAIN_MAX = 5.0             # s at most spent draining
TAKE_BATCH = 256            # messages taken from one queue before moving to the next
TAKE_BUDGET = 0.05          # s of taking before the executor gets a turn (timers, discovery)
POLL_PERIOD = 0.002         # s between drains while messages flow (a batch builds up in the queues)
SPIN_PERIOD = 0.05          # s: under traffic the executor (timers, discovery, services) runs this often
IDLE_WAIT = 0.1             # s: without traffic, block in the executor at most this long
#: Fast DDS caps every reader's history at resourceLimitsQos.max_samples (5000 by default),
#: whatever the keep_last depth; the recorder lifts that cap (up to the qos_depth maximum)
#: with a default data_reader profile, unless the user brings their own Fast DDS profiles.
_READER_PROFILE = (
    '<?xml version="1.0" encoding="UTF-8" ?>\n<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">'
    '<data_reader profile_name="antenna_es_bag_recorder" is_default_profile="true"><topic><resourceLimitsQos>'
    f'<max_samples>{MAX_DEPTH}</max_samples><max_samples_per_instance>{MAX_DEPTH}</max_samples_per_instance>'
    '</resourceLimitsQos></topic></data_reader></profiles>\n')
_PROFILE_VARS = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')


class BagRecorder(ParamNode):
    """Subscribes (raw) to the selected topics and writes everything to one bag."""

    def __init__(self) -> None:
        super().__init__('bag_recorder')
        v = ParamSet(self, PARAMS, check=recorder_check).values
        self.wanted: set[str] | None = {self.resolve_topic_name(t) for t in v['topics']} or None
        self.depth = v['qos_depth']
        try:
            self.writer = BagWriter(v['output'], custom_data=parse_custom_data(v['custom_data']),
                                    chunk_size=v['chunk_size']).open()
        except BagError as exc:
            raise ConfigError(f"parameter 'output': {exc}") from None
        self.received: dict[str, int] = {}
        self.taken = 0                          # messages taken so far, all topics
        self._subs: dict[str, Any] = {}
        self._writers: dict[str, Callable[[bytes, int, int], None]] = {}
        self._takers: dict[str, Callable[[int], int]] = {}
        self._warned: set[str] = set()
        self.discover()
        self.create_timer(DISCOVERY_PERIOD, self.discover)
        if v['flush_period'] > 0:
            self.create_timer(v['flush_period'], self.writer.flush)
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
        take_batch = raw_taker(sub)
        write = self._writers[topic]
        received = self.received
        time_ns = time.time_ns

        def record(data: bytes, info: dict[str, int]) -> None:
            recv = info.get('received_timestamp') or time_ns()
            write(data, recv, info.get('source_timestamp') or recv)

        def take(limit: int) -> int:
            n = take_batch(limit, record) if take_batch is not None else 0
            received[topic] += n
            return n
        return take

    def take_all(self) -> int:
        """Take what is pending on every subscription, round robin in batches of TAKE_BATCH, until all
        queues are empty or TAKE_BUDGET s passed (timers and discovery still run under load); how many."""
        total, deadline, takers = 0, time.monotonic() + TAKE_BUDGET, list(self._takers.values())
        while True:
            n = sum(take(TAKE_BATCH) for take in takers)
            total += n
            if n == 0 or time.monotonic() > deadline:
                self.taken += total
                return total

    def _warn_once(self, topic: str, text: str) -> None:
        if topic not in self._warned:
            self._warned.add(topic)
            self.get_logger().warning(text)

    def discover(self) -> None:
        """Subscribe to every wanted topic that has a publisher and no subscription yet."""
        for topic, types in self.get_topic_names_and_types():
            if topic in self._subs or (topic not in self.wanted if self.wanted else topic_or_service_is_hidden(topic)):
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if publishers:
                if len(types) > 1:
                    self._warn_once(topic, f'{topic} has several types {types}; recording {types[0]}')
                self._subscribe(topic, types[0], publishers)

    def _subscribe(self, topic: str, msgtype: str, publishers: list[Any]) -> None:
        try:
            msg_class = message_class(msgtype)
        except ConfigError:
            self._warn_once(topic, f'{topic}: type {msgtype} is not installed here; not recorded')
            return
        offered = [p.qos_profile for p in publishers]
        digest = str(publishers[0].topic_type_hash)
        try:
            self.writer.add_topic(topic, msgtype, offered_qos_profiles=[qos_to_dict(q) for q in offered],
                                  type_description_hash=None if digest == 'INVALID' else digest)
        except BagError as exc:
            self._warn_once(topic, f'{topic}: {exc}; not recorded')
            return
        self.received[topic] = 0
        self._writers[topic] = self.writer.message_writer(topic)
        sub = self.create_subscription(msg_class, topic, self._callback(topic),
                                       adapted_qos(offered, self.depth), raw=True)
        self._subs[topic] = sub
        self._takers[topic] = self._taker(topic, sub)
        self.get_logger().debug(f'subscribed to {topic} [{msgtype}]')

    def run(self, executor: SingleThreadedExecutor, stopper: Stopper) -> None:
        """Record until a signal, then take what already arrived; a failure (e.g. a full disk)
        ends the recording with what was written so far (:meth:`on_exit` closes the bag)."""
        try:
            # batches while messages flow, the executor (timers, discovery, parameter services)
            # every SPIN_PERIOD, and blocking in it when there is no traffic
            last_spin = 0.0
            while not stopper.stopped:
                if self.take_all():
                    time.sleep(POLL_PERIOD)
                    if time.monotonic() - last_spin < SPIN_PERIOD:
                        continue
                    executor.spin_once(timeout_sec=0.0)
                else:
                    before = self.taken
                    executor.spin_once(timeout_sec=IDLE_WAIT)
                    if self.taken - before > 1:         # a burst arrived: batch from now on
                        time.sleep(POLL_PERIOD)
                last_spin = time.monotonic()
            self._drain(executor)
        except ExternalShutdownException:
            raise
        except Exception as exc:
            raise NodeError(f'recording stopped: {type(exc).__name__}: {exc}') from exc

    def _drain(self, executor: SingleThreadedExecutor) -> None:
        """Take what already arrived (ends after DRAIN_QUIET s without a message, or DRAIN_MAX s)."""
        deadline = time.monotonic() + DRAIN_MAX
        quiet_since = time.monotonic()
        while True:                           # always take before deciding it is quiet
            if self.take_all():
                quiet_since = time.monotonic()
                continue
            now = time.monotonic()
            if now - quiet_since >= DRAIN_QUIET or now > deadline:
                return
            executor.spin_once(timeout_sec=0.01)

    def on_exit(self) -> None:
        """Log the per-topic counts and close the bag (summary, metadata.yaml)."""
        for topic in sorted(self.received):             # first: they are true even if closing fails
            self.get_logger().info(f'{topic}: {self.received[topic]} messages')
        self.writer.close()
        self.get_logger().info(f'bag {self.writer.path} closed: {self.writer.message_count} messages')


def _reader_profile() -> Callable[[], None]:
    """Write the Fast DDS reader profile and point the environment at it (before rclpy.init); returns
    what removes it again once the node's participant has read it (not for child processes)."""
    if any(os.environ.get(var) for var in _PROFILE_VARS):
        return lambda: None                     # the user's own profiles
    fd, path = tempfile.mkstemp(prefix='antenna_es_recorder_', suffix='.xml')
    with os.fdopen(fd, 'w') as fh:
        fh.write(_READER_PROFILE)
    os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = path

    def drop() -> None:
        if os.path.exists(path):
            os.environ.pop('FASTRTPS_DEFAULT_PROFILES_FILE', None)
            os.unlink(path)
    return drop


def main(args: list[str] | None = None) -> None:
    user = [var for var in _PROFILE_VARS if os.environ.get(var)]
    drop = _reader_profile()

    def factory(_stopper: Stopper) -> BagRecorder:
        try:
            node = BagRecorder()
        finally:
            drop()
        if user and node.depth > 5000:
            node.get_logger().info(f'using your Fast DDS profiles ({", ".join(user)}); their data_reader '
                                   f'resourceLimitsQos.max_samples (Fast DDS default 5000) caps qos_depth {node.depth}')
        return node
    try:
        code = run_node(factory, args)
    finally:
        drop()                      # rclpy.init refused the arguments: no node was made
    exit_process(code)


if __name__ == '__main__':
    sys.exit(main())
