"""Lockstep plumbing of plant_simulator: writers matched before the first sample, the source synchronised.

``source_sync``: before measuring sample k the plant publishes ``/clock`` t_k and
waits for the direction (stamped t_k) and level the source publishes for that
tick (signal_source ``publish_on_clock``), so sample k uses the source of t_k
exactly, as :func:`antenna_es.core.loop.simulate` does.
"""
from __future__ import annotations

import time
from typing import Any, Callable

from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from antenna_es.nodes.rclpy_private import drain, service_executor, wait_any
from antenna_es.nodes.runtime import Stopper, stamp_from_seconds

__all__ = ['SourceSync', 'take_until', 'writers_matched']


def writers_matched(node: Node, publishers: list[Any], executor: Any, stopper: Stopper, timeout: float) -> bool:
    """Turn ``executor`` until each writer has matched every subscriber the graph shows on its topic (at
    most ``timeout`` s): volatile topics, so a reader matched late would miss the first samples."""
    deadline = time.monotonic() + timeout
    while not stopper.stopped and time.monotonic() < deadline:
        if all(pub.get_subscription_count() >= node.count_subscribers(pub.topic_name) for pub in publishers):
            return True
        executor.spin_once(timeout_sec=0.01)
    return False


def take_until(fast: Any, handler: Callable[[Any], None], done: Callable[[], bool], timeout: float, stopper: Stopper,
               executor: Any = None) -> bool:
    """Hand the messages ``fast`` (a FastTake) takes to ``handler`` until ``done()``: True; False once
    ``timeout`` s passed without it.  With ``executor``, it gets a turn whenever nothing came in 20 ms."""
    deadline = time.monotonic() + timeout
    while not done() and not stopper.stopped:
        msg = fast.take(min(0.02, max(0.0, deadline - time.monotonic())))
        if msg is not None:
            handler(msg)
        elif time.monotonic() >= deadline:
            return False
        elif executor is not None:
            service_executor(executor)
    return True


class SourceSync:
    """The plant's side of ``source_sync`` (see the module text); counts the source's messages as the
    plant's handlers take them (:meth:`took_direction`, :meth:`took_level`)."""

    def __init__(self, node: Node, clock_pub: Any, dir_sub: Any, level_sub: Any, guard: Any,
                 on_direction: Callable[[Any], None], on_level: Callable[[Any], None]) -> None:
        self.node, self.clock_pub, self.guard = node, clock_pub, guard
        self._subs = [(level_sub, on_level), (dir_sub, on_direction)]
        self.msg = Clock()
        self.dir_stamp: tuple[int, int] | None = None
        self.dir_count = self.level_count = 0
        self.timeouts = 0

    def took_direction(self, stamp: Any) -> None:
        self.dir_stamp = (stamp.sec, stamp.nanosec)
        self.dir_count += 1

    def took_level(self) -> None:
        self.level_count += 1

    def missing(self) -> list[str]:
        """What the sync still lacks before the first sample: a source that takes the /clock ticks."""
        dir_topic, clock_topic = self._subs[1][0].topic_name, self.clock_pub.topic_name
        sources = {(i.node_namespace, i.node_name) for i in self.node.get_publishers_info_by_topic(dir_topic)}
        clocked = {(i.node_namespace, i.node_name) for i in self.node.get_subscriptions_info_by_topic(clock_topic)}
        if sources & clocked:
            return []
        return [f'the source subscribed to {clock_topic} (source_sync: signal_source publish_on_clock:=true)']

    def sync(self, t: float, executor: Any, stopper: Stopper, timeout: float) -> bool:
        """Publish /clock ``t`` and wait (at most ``timeout`` s) for the source's direction of ``t`` and a
        level; False on a timeout (counted: the plant then uses the latest)."""
        stamp_from_seconds(self.msg.clock, t)
        want = (self.msg.clock.sec, self.msg.clock.nanosec)
        n_dir, n_level = self.dir_count, self.level_count
        start = time.monotonic()
        deadline, resend = start + timeout, start + 0.1
        self.clock_pub.publish(self.msg)
        subs = [sub for sub, _ in self._subs]
        while not stopper.stopped:
            if self.dir_count > n_dir and self.dir_stamp == want and self.level_count > n_level:
                return True
            now = time.monotonic()
            if now > deadline:
                self.timeouts += 1
                return False
            if now > resend:                       # a tick lost before the source's /clock reader matched
                self.clock_pub.publish(self.msg)
                resend = now + 0.1
                service_executor(executor)
            wait_any(self.node, subs, self.guard, 0.02, executor)
            for sub, handler in self._subs:
                drain(sub, handler)
        return True
