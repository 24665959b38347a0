"""bag_player: republish a recorded bag with its original timing (scaled) and QoS.

Parameters (all read at start-up):
  bag (string)                   bag directory or .mcap file (required)
  rate (double, 1.0)             playback speed factor, > 0 (2.0 = twice as fast)
  topics (string[], [])          topics to replay ([] = every recorded topic)
  loop (bool, false)             start again at the end (until SIGINT)
  clock (bool, false)            publish /clock from the bag's time (the recorded /clock is then not replayed)
  clock_frequency (double, 100)  /clock messages per second of wall time, > 0
  start (double, 0.0)            skip the first ``start`` s of the bag, >= 0
  duration (double, 0.0)         play only ``duration`` s of bag time from ``start`` (0 = to the end), >= 0
  wait_for_subscribers (double, 0.0)
                                 before playing, wait up to this many s until every replayed topic has a
                                 subscriber (0 = do not wait)

Messages are published as the recorded CDR bytes (no deserialisation) at
``wall0 + (log_time − t_begin) / rate``, on publishers whose QoS follows the
recorded ``offered_qos_profiles``: reliable unless a recorded publisher was best
effort, transient-local only if every recorded publisher was, keep-last with the
recorded depth (at least 10).  The node exits 0 at the end of the bag and on
SIGINT/SIGTERM; bad parameters or a bad bag: one ``error: ...`` line, exit 2.

    bag_player --ros-args -p bag:=bags/run1 -p rate:=2.0 -p "topics:=['/received_power']"
"""
from __future__ import annotations

import importlib
import signal
import sys
import threading
import time
from typing import Any

import yaml

from antenna_es.errors import AntennaEsError, ConfigError

CLOCK_TOPIC = '/clock'


def message_class(msgtype: str) -> Any:
    """The rclpy message class of ``pkg/msg/Type`` (raises ConfigError if not installed)."""
    parts = msgtype.split('/')
    if len(parts) != 3 or parts[1] != 'msg':
        raise ConfigError(f'message type {msgtype!r} is not of the form pkg/msg/Type')
    try:
        return getattr(importlib.import_module(f'{parts[0]}.msg'), parts[2])
    except (ImportError, AttributeError):
        raise ConfigError(f'message type {msgtype} is not installed (no Python module {parts[0]}.msg '
                          f'with {parts[2]})') from None


def qos_from_offered(text: str) -> Any:
    """An rclpy QoSProfile matching the recorded offered QoS (YAML list, rosbag2 v9 layout)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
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


def _make_node_class() -> type:
    from rcl_interfaces.msg import ParameterDescriptor
    from rclpy.node import Node

    class BagPlayer(Node):
        """Replays one bag; :meth:`start` begins playback in a worker thread, ``done`` is set at the end."""

        def __init__(self, **kwargs: Any) -> None:
            super().__init__('bag_player', **kwargs)
            from antenna_es.bag.reader import BagReader

            def declare(name: str, default: Any, description: str, number: bool = False) -> Any:
                # numbers: dynamic typing so `rate:=2` (an integer on the command line) works too
                desc = ParameterDescriptor(description=description, read_only=True, dynamic_typing=number)
                value = self.declare_parameter(name, default, desc).value
                if number:
                    if isinstance(value, bool) or not isinstance(value, (int, float)):
                        raise ConfigError(f"parameter '{name}' must be a number, got {value!r}")
                    return float(value)
                return value

            from rclpy.parameter import Parameter
            try:
                self.bag_path = str(declare('bag', '', 'bag directory or .mcap file'))
                self.rate = declare('rate', 1.0, 'playback speed factor (> 0)', True)
                topics = self.declare_parameter('topics', Parameter.Type.STRING_ARRAY, ParameterDescriptor(
                    description='topics to replay (unset or [] = all)', read_only=True)).value
                self.loop = bool(declare('loop', False, 'start again at the end of the bag'))
                self.clock = bool(declare('clock', False, 'publish /clock from the bag time'))
                self.clock_frequency = declare('clock_frequency', 100.0, '/clock messages per s (> 0)', True)
                self.start_s = declare('start', 0.0, 's of bag time to skip (>= 0)', True)
                self.duration_s = declare('duration', 0.0, 's of bag time to play (0 = to the end)', True)
                self.wait_s = declare('wait_for_subscribers', 0.0,
                                      'wait up to this many s for subscribers (0 = no wait)', True)
            except AntennaEsError:
                raise
            except Exception as exc:          # rclpy's InvalidParameterTypeException and friends
                raise ConfigError(f'bag_player: {exc}') from None
            if not self.bag_path:
                raise ConfigError("parameter 'bag' is required: a bag directory or .mcap file")
            for name, value in (('rate', self.rate), ('clock_frequency', self.clock_frequency)):
                if not (value > 0 and value < float('inf')):
                    raise ConfigError(f"parameter '{name}' must be a finite number > 0, got {value!r}")
            for name, value in (('start', self.start_s), ('duration', self.duration_s),
                                ('wait_for_subscribers', self.wait_s)):
                if not (value >= 0 and value < float('inf')):
                    raise ConfigError(f"parameter '{name}' must be a finite number >= 0 s, got {value!r}")
            self.reader = BagReader(self.bag_path).open()
            try:
                self._setup(list(topics or []))
            except BaseException:
                self.reader.close()
                raise
            self.done = threading.Event()
            self._stop = threading.Event()
            self._thread: threading.Thread | None = None
            self.error: BaseException | None = None

        def _setup(self, wanted: list[str]) -> None:
            recorded = self.reader.topics
            if self.reader.message_count == 0:
                raise ConfigError(f'{self.bag_path} holds no messages (an empty recording); nothing to replay')
            for topic in wanted:
                if topic not in recorded:
                    known = ', '.join(sorted(recorded)) or 'none'
                    raise ConfigError(f'topic {topic} is not in {self.bag_path} (recorded topics: {known})')
            names = wanted or sorted(recorded)
            if self.clock and CLOCK_TOPIC in names:
                if wanted:
                    raise ConfigError(f'topics lists {CLOCK_TOPIC} and clock is true: replay the recorded '
                                      f'/clock or publish one from the bag time, not both')
                names.remove(CLOCK_TOPIC)
                self.get_logger().info('not replaying the recorded /clock: publishing /clock from the bag time')
            self.publishers_: dict[str, Any] = {}
            for topic in names:
                info = recorded[topic]
                try:
                    cls = message_class(info.msgtype)
                except ConfigError:
                    if wanted:
                        raise
                    self.get_logger().warning(f'skipping {topic}: type {info.msgtype} is not installed')
                    continue
                self.publishers_[topic] = self.create_publisher(cls, topic, qos_from_offered(info.offered_qos_profiles))
            if not self.publishers_ and not self.clock:
                raise ConfigError(f'{self.bag_path}: nothing to replay (no topics with installed types)')
            self.counts = dict.fromkeys(self.publishers_, 0)
            self._clock_pub = None
            if self.clock:
                from rclpy.qos import QoSProfile, ReliabilityPolicy
                from rosgraph_msgs.msg import Clock
                self._clock_msg = Clock()
                self._clock_pub = self.create_publisher(
                    Clock, CLOCK_TOPIC, QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
            start = self.reader.start_time
            self.t_begin = start + int(round(self.start_s * 1e9))
            end = self.reader.end_time
            if self.t_begin > end:
                raise ConfigError(f"parameter 'start' ({self.start_s:g} s) is past the end of {self.bag_path} "
                                  f'({(end - start) * 1e-9:.3f} s long)')
            self.t_end = min(end, self.t_begin + int(round(self.duration_s * 1e9))) if self.duration_s else end

        # -- playback ------------------------------------------------------------------
        def start(self) -> None:
            self._thread = threading.Thread(target=self._run, name='bag_player', daemon=True)
            self._thread.start()

        def stop(self) -> None:
            self._stop.set()

        def _run(self) -> None:
            try:
                self._wait_for_subscribers()
                while not self._stop.is_set():
                    self._play_once()
                    if not self.loop:
                        break
                for pub in self.publishers_.values():
                    if pub.qos_profile.reliability.name == 'RELIABLE' and not self._stop.is_set():
                        from rclpy.duration import Duration
                        pub.wait_for_all_acked(Duration(seconds=1.0))
                self.get_logger().info('replayed ' + ', '.join(f'{t} {n}' for t, n in self.counts.items()))
            except BaseException as exc:       # reported by main(), never swallowed
                self.error = exc
            finally:
                self.done.set()

        def _wait_for_subscribers(self) -> None:
            if self.wait_s <= 0:
                return
            deadline = time.monotonic() + self.wait_s
            pubs = list(self.publishers_.values()) + ([self._clock_pub] if self._clock_pub else [])
            while not self._stop.is_set() and time.monotonic() < deadline:
                if all(p.get_subscription_count() > 0 for p in pubs):
                    return
                self._stop.wait(0.01)
            missing = [p.topic_name for p in pubs if p.get_subscription_count() == 0]
            if missing and not self._stop.is_set():
                self.get_logger().warning(f'no subscriber after {self.wait_s:g} s on {", ".join(missing)}; '
                                          'playing anyway')

        def _publish_clock(self, bag_ns: int) -> None:
            self._clock_msg.clock.sec, self._clock_msg.clock.nanosec = divmod(int(bag_ns), 1_000_000_000)
            self._clock_pub.publish(self._clock_msg)

        def _play_once(self) -> None:
            rate, t_begin, stop = self.rate, self.t_begin, self._stop
            clock_period = 1.0 / self.clock_frequency
            wall0 = time.monotonic()
            next_clock = wall0
            topics = list(self.publishers_)

            def wait_until(due: float) -> None:
                nonlocal next_clock
                while not stop.is_set():
                    now = time.monotonic()
                    if self._clock_pub is not None and now >= next_clock:
                        # clamped: the clock never passes the window's end (and so never runs back)
                        self._publish_clock(min(self.t_end, t_begin + int((now - wall0) * rate * 1e9)))
                        next_clock += clock_period * max(1, int((now - next_clock) / clock_period) + 1)
                    remaining = due - now
                    if remaining <= 0:
                        return
                    if self._clock_pub is not None:
                        remaining = min(remaining, max(0.0, next_clock - now))
                    stop.wait(remaining)

            messages = self.reader.messages(topics) if topics else iter(())
            for msg in messages:
                if stop.is_set():
                    return
                if msg.log_time < t_begin:
                    continue
                if msg.log_time > self.t_end:
                    break
                wait_until(wall0 + (msg.log_time - t_begin) * 1e-9 / rate)
                if stop.is_set():
                    return
                self.publishers_[msg.topic].publish(msg.data)
                self.counts[msg.topic] += 1
            if self._clock_pub is not None:          # let /clock reach the end of the window
                wait_until(wall0 + (self.t_end - t_begin) * 1e-9 / rate)
                if not stop.is_set():
                    self._publish_clock(self.t_end)

        def destroy_node(self) -> None:
            self.stop()
            if self._thread is not None:
                self._thread.join(timeout=5.0)
            self.reader.close()
            super().destroy_node()

    return BagPlayer


def play(parameter_overrides: list | None = None, args: list[str] | None = None) -> int:
    """Start rclpy, replay, shut down; 0 at the end of the bag or on SIGINT/SIGTERM.

    Bad parameters or a bad bag raise :class:`AntennaEsError` (rclpy is shut down first).
    """
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop_requested = threading.Event()
    previous = {}

    def on_signal(signum: int, frame: Any) -> None:
        stop_requested.set()

    for sig in (signal.SIGINT, signal.SIGTERM):
        previous[sig] = signal.signal(sig, on_signal)
    node = None
    try:
        node = _make_node_class()(parameter_overrides=parameter_overrides or [])
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        node.start()
        while not node.done.is_set():
            if stop_requested.is_set():
                node.stop()
                node.done.wait(5.0)
                break
            executor.spin_once(timeout_sec=0.05)
        if node.error is not None and not stop_requested.is_set():
            error = node.error
            if isinstance(error, AntennaEsError):
                raise error
            raise AntennaEsError(f'bag_player: playback of {node.bag_path} failed: {error}')
        return 0
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def main(args: list[str] | None = None) -> int:
    try:
        return play(args=args if args is not None else sys.argv)
    except AntennaEsError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
