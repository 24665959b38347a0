"""Every use of rclpy's private API, in one place, each with a public fallback.

The lockstep round trip takes messages without an executor turn and publishes
CDR bytes (an executor round rebuilds its wait set over every entity; the
per-call wrappers cost microseconds), and parameter refusals are
reworded.  These reach into rclpy internals that are not part of its API, so
they are used only on the rclpy version they were written and tested against
(:data:`TESTED`); on any other version (or when an attribute is missing) the
public API is used instead: slower, same behaviour.
"""
from __future__ import annotations

import importlib.metadata
import os
import time
from typing import Any, Callable

from rclpy.executors import ConditionReachedException, ShutdownException, TimeoutException
from rclpy.node import Node

__all__ = ['ENABLED', 'FastTake', 'ReasonedNode', 'TESTED', 'drain', 'parameter_overrides', 'raw_publisher',
           'raw_taker', 'service_executor', 'wait_any']

#: rclpy versions (package metadata) this module's private calls were written against
TESTED = ('7.1.5', '7.1.6')


def _version() -> str:
    try:
        return importlib.metadata.version('rclpy')
    except importlib.metadata.PackageNotFoundError:     # a ROS install: rclpy is not a pip distribution
        import rclpy
        return getattr(rclpy, '__version__', '')


def _implementation() -> Any:
    try:
        from rclpy.impl.implementation_singleton import rclpy_implementation
    except ImportError:
        return None
    return rclpy_implementation if hasattr(rclpy_implementation, 'WaitSet') else None


VERSION = _version()
_IMPL = _implementation() if VERSION in TESTED and os.environ.get('ANTENNA_ES_PUBLIC_RCLPY') != '1' else None
#: whether the private fast paths are in use (set ANTENNA_ES_PUBLIC_RCLPY=1 to force the public API)
ENABLED = _IMPL is not None


def raw_publisher(publisher: Any) -> Callable[[bytes], None]:
    """A function publishing CDR bytes on ``publisher``: the C++ ``publish_raw`` without rclpy's
    per-call type check and context guard (not for use after destroying the publisher), or
    ``publisher.publish`` (which takes bytes too)."""
    raw = getattr(getattr(publisher, 'handle', None), 'publish_raw', None) if ENABLED else None
    return raw if callable(raw) else publisher.publish


def _take(subscription: Any) -> Any:
    got = subscription.handle.take_message(subscription.msg_type, subscription.raw)
    return None if got is None else got[0]


def raw_taker(subscription: Any) -> Callable[[int, Callable[[bytes, dict[str, int]], None]], int] | None:
    """``take(limit, write) -> n``: hand up to ``limit`` pending messages of a raw subscription to
    ``write(CDR bytes, message info)`` straight from its queue, under one hold of its handle; None on
    the public API (then the executor delivers each message to the subscription's callback)."""
    if not ENABLED:
        return None
    handle, msg_type = subscription.handle, subscription.msg_type

    def take(limit: int, write: Callable[[bytes, dict[str, int]], None]) -> int:
        n = 0
        with handle:
            take_message = handle.take_message
            while n < limit:
                taken = take_message(msg_type, True)
                if taken is None:
                    break
                write(*taken)
                n += 1
        return n
    return take


def drain(subscription: Any, handler: Callable[[Any], None]) -> int:
    """Hand every message waiting on ``subscription`` to ``handler`` now; how many.  Public API: none
    (the executor delivers them on its next turn), 0."""
    if not ENABLED:
        return 0
    n = 0
    msg = _take(subscription)
    while msg is not None:
        handler(msg)
        n += 1
        msg = _take(subscription)
    return n


def wait_any(node: Node, subscriptions: list[Any], guard: Any, timeout: float, executor: Any) -> None:
    """Wait at most ``timeout`` s until one of ``subscriptions`` has a message (or ``guard`` fires),
    without an executor turn; public API: one executor turn (which also runs the callbacks)."""
    if not ENABLED:
        executor.spin_once(timeout_sec=timeout)
        return
    ws = _IMPL.WaitSet(len(subscriptions), 1, 0, 0, 0, 0, node.context.handle)
    for sub in subscriptions:
        ws.add_subscription(sub.handle)
    ws.add_guard_condition(guard.handle)
    ws.wait(int(timeout * 1e9))


class FastTake:
    """Wait for and take the next message of one subscription, bypassing the executor.

    A wait set holding just this subscription and a wake-up guard (the
    node's Stopper triggers it) costs a fraction of an executor turn.  The
    subscription stays in the executor too, so either path may take a
    message; both call the same handler.  ``busy_wait``: poll this long
    (yielding the CPU) before sleeping, which keeps a waiting CPU warm.
    Public API: :meth:`take` turns ``executor`` once, which runs the
    subscription's callback itself, and returns None.
    """

    def __init__(self, node: Node, subscription: Any, guard: Any, executor: Any, busy_wait: float = 0.0) -> None:
        self._sub = subscription
        self._guard = guard
        self._executor = executor
        self.busy_wait = busy_wait
        self._ws = _IMPL.WaitSet(1, 1, 0, 0, 0, 0, node.context.handle) if ENABLED else None

    def take(self, timeout: float) -> Any | None:
        """The next message, or None after ``timeout`` s (or on a wake-up)."""
        if self._ws is None:
            self._executor.spin_once(timeout_sec=timeout)
            return None
        msg = _take(self._sub)
        if msg is not None:
            return msg
        if self.busy_wait > 0.0:
            start = time.perf_counter()
            end = start + min(self.busy_wait, timeout)
            while time.perf_counter() < end:
                os.sched_yield()
                msg = _take(self._sub)
                if msg is not None:
                    return msg
            timeout -= time.perf_counter() - start      # the whole call lasts at most ``timeout``
            if timeout <= 0.0:
                return None
        ws = self._ws
        ws.clear_entities()
        ws.add_subscription(self._sub.handle)
        ws.add_guard_condition(self._guard.handle)
        ws.wait(int(timeout * 1e9))
        return _take(self._sub)


def service_executor(executor: Any, rounds: int = 4) -> None:
    """Run what is ready (parameter services, slow topics, timers), at most ``rounds`` callbacks,
    without blocking, stopping at the first empty round (each round rebuilds the wait set)."""
    for _ in range(rounds):
        try:
            handler, _entity, _node = executor.wait_for_ready_callbacks(timeout_sec=0.0)
        except (TimeoutException, ShutdownException, ConditionReachedException):
            return
        handler()
        if handler.exception() is not None:
            raise handler.exception()
        handler.result()


def parameter_overrides(node: Node) -> dict[str, Any]:
    """The node's parameter overrides from the command line and params files ({} on the public API:
    then an integer given for a double is refused instead of converted, and unknown names go unnamed)."""
    return dict(getattr(node, '_parameter_overrides', None) or {}) if ENABLED else {}


class ReasonedNode(Node):
    """A Node whose descriptor checks (type, range, read-only) give :meth:`reword`'s reasons.

    rclpy checks a live value against the descriptor before any callback and
    answers e.g. "Wrong parameter type, expected 'Type.DOUBLE' got
    'Type.STRING'", which names neither the parameter nor what is allowed.
    The decision stays rclpy's; only the reason is rewritten (on the public
    API rclpy's own wording stays).
    """

    def reword(self, name: str, value: Any, type_name: str, reason: str) -> str:
        return reason

    if ENABLED and hasattr(Node, '_apply_descriptor'):
        def _apply_descriptor(self, parameter, descriptor=None, check_read_only=True):
            result = super()._apply_descriptor(parameter, descriptor, check_read_only)
            if not result.successful:
                result.reason = self.reword(parameter.name, parameter.value, parameter.type_.name.lower(),
                                            result.reason)
            return result
