"""bag_player: republish a recorded bag with its original timing (scaled) and QoS.

Parameters: :data:`PARAMS` (all read-only; ``bag`` is required).  Messages are
published as the recorded CDR bytes (no deserialisation) at
``wall0 + (log_time − t_begin) / rate``, on publishers whose QoS follows the
recorded ``offered_qos_profiles``: reliable unless a recorded publisher was best
effort, transient-local only if every recorded publisher was, keep-last with the
recorded depth (at least 10).  Playback runs on a worker thread while the
executor serves the node.  Exit 0 at the end of the bag and on SIGINT/SIGTERM;
bad parameters or a bad bag: one ``error: ...`` line, exit 2 (:func:`run_node`).

    bag_player --ros-args -p bag:=bags/run1 -p rate:=2.0 -p "topics:=['/received_power']"
"""
from __future__ import annotations

import signal
import sys
import threading
import time
from typing import Any

from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from antenna_es.bag.errors import BagError
from antenna_es.bag.reader import BagReader
from antenna_es.errors import AntennaEsError, ConfigError
from antenna_es.nodes.params import ParamNode, ParamSet
from antenna_es.nodes.qos import qos_from_offered
from antenna_es.nodes.runtime import NodeError, Stopper, exit_process, run_node
from antenna_es.nodes.specs import BAG_PLAYER as PARAMS
from antenna_es.nodes.specs import player_check
from antenna_es.nodes.wire import message_class

CLOCK_TOPIC = '/clock'
class BagPlayer(ParamNode):
    """Replays one bag: :meth:`run` plays it on a worker thread, ``done`` is set at the end."""

    def __init__(self, parameter_overrides: list[Parameter] | None = None) -> None:
        super().__init__('bag_player', parameter_overrides=parameter_overrides or [])
        v = ParamSet(self, PARAMS, check=player_check).values
        self.bag_path, self.rate, self.loop, self.clock = v['bag'], v['rate'], v['loop'], v['clock']
        self.clock_frequency, self.wait_s = v['clock_frequency'], v['wait_for_subscribers']
        self.done = threading.Event()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.error: BaseException | None = None
        try:
            self.reader = BagReader(self.bag_path).open()
        except BagError as exc:
            raise ConfigError(str(exc)) from None
        try:
            self._setup(v['topics'], v['start'], v['duration'])
        except BaseException:
            self.reader.close()
            raise

    def _setup(self, wanted: list[str], start_s: float, duration_s: float) -> None:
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
            self._clock_msg = Clock()
            self._clock_pub = self.create_publisher(
                Clock, CLOCK_TOPIC, QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        start = self.reader.start_time
        self.t_begin = start + int(round(start_s * 1e9))
        end = self.reader.end_time
        if self.t_begin > end:
            raise ConfigError(f"parameter 'start' ({start_s:g} s) is past the end of {self.bag_path} "
                              f'({(end - start) * 1e-9:.3f} s long)')
        self.t_end = min(end, self.t_begin + int(round(duration_s * 1e9))) if duration_s else end

    def run(self, executor: SingleThreadedExecutor, stopper: Stopper) -> None:
        """Play on a worker thread; the executor serves the node until the end or a signal."""
        self._thread = threading.Thread(target=self._play, name='bag_player', daemon=True)
        self._thread.start()
        while not self.done.is_set() and not stopper.stopped:
            executor.spin_once(timeout_sec=0.05)
        self._stop.set()
        self.done.wait(5.0)
        if self.error is not None and not stopper.stopped:
            if isinstance(self.error, AntennaEsError):     # e.g. a damaged chunk: a bad bag, as at start
                raise ConfigError(str(self.error)) from self.error
            raise NodeError(f'playback of {self.bag_path} failed: {type(self.error).__name__}: {self.error}')

    def _play(self) -> None:
        try:
            self._wait_for_subscribers()
            while not self._stop.is_set():
                self._play_once()
                if not self.loop:
                    break
            for pub in self.publishers_.values():
                if pub.qos_profile.reliability == ReliabilityPolicy.RELIABLE and not self._stop.is_set():
                    pub.wait_for_all_acked(Duration(seconds=1.0))
            self.get_logger().info('replayed ' + ', '.join(f'{t} {n}' for t, n in self.counts.items()))
        except BaseException as exc:       # reported by run(), never swallowed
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
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        self.reader.close()
        super().destroy_node()


def play(parameter_overrides: list[Parameter] | None = None, args: list[str] | None = None) -> int:
    """Replay in this process (``antenna-es replay``): :func:`run_node` with these overrides (0 at
    the end or on SIGINT/SIGTERM, 2 after one ``error:`` line); the signal handlers are restored."""
    previous = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        return run_node(lambda _stopper: BagPlayer(parameter_overrides), args)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def main(args: list[str] | None = None) -> None:
    exit_process(run_node(lambda _stopper: BagPlayer(), args))


if __name__ == '__main__':
    sys.exit(main())
