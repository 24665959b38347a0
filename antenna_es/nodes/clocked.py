"""es_controller's ticks on simulated time (``pacing:=clock``): one tick per control slot of ``/clock``.

With ``use_sim_time`` the ticks must follow the plant's ``/clock``.  An rclpy
timer on the ROS clock does (``pacing:=timer``), but it loses ticks and their
timing: rclpy's own ``/clock`` subscription keeps one message, so a second
``/clock`` before the timer ran skips a slot, and a tick runs two or three
executor rounds after its ``/clock`` arrived, so when a command starts to act
on the plant varies by tenths of a millisecond.  :class:`ClockedTicks` waits
on the power subscription and a ``/clock`` subscription of its own (reliable,
deep) together, takes the waiting power samples first, then ticks at each
``/clock`` time that reaches the next slot, without an executor round; the
executor gets a turn every ``SERVICE_PERIOD`` just after a tick (parameter
services, diagnostics, and rclpy's ``/clock`` for the node clock).
"""
from __future__ import annotations

import math
from typing import Any, Callable

from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock

from antenna_es.errors import ConfigError
from antenna_es.nodes.qos import LOCKSTEP_QOS
from antenna_es.nodes.rclpy_private import drain, service_executor, wait_any
from antenna_es.nodes.runtime import SERVICE_PERIOD, Stopper, WallRate
from antenna_es.nodes.wire import read_clock

__all__ = ['ClockedTicks']


class ClockedTicks:
    """Ticks ``tick(t)`` at the ``/clock`` times ``t`` that reach the next slot of ``period`` s
    (slots on the grid of the first tick's time)."""

    def __init__(self, node: Node, period: float, tick: Callable[[float], None]) -> None:
        if not node.get_parameter('use_sim_time').value:
            raise ConfigError("parameter 'pacing' = clock ticks on /clock and needs use_sim_time:=true; allowed "
                              "without it: auto, timer, loop")
        self.period = float(period)
        self._tick = tick
        self._first: float | None = None
        self._next = -math.inf
        # the same handler on both paths: the executor may take a /clock message too
        self.sub = node.create_subscription(Clock, '/clock', self.on_clock, LOCKSTEP_QOS, raw=True)

    def on_clock(self, raw: bytes) -> None:
        t = read_clock(raw)
        if t is None:
            clock = deserialize_message(raw, Clock).clock
            t = clock.sec + clock.nanosec * 1e-9
        if t < self._next - 1e-9:
            return
        if self._first is None:
            self._first = t
        self._next = self._first + (math.floor((t - self._first) / self.period + 1e-6) + 1) * self.period
        self._tick(t)

    def run(self, node: Node, executor: Any, stopper: Stopper, power_sub: Any, on_power: Callable[[Any], None],
            guard: Any) -> None:
        slow = WallRate(SERVICE_PERIOD)
        subs = [power_sub, self.sub]
        while not stopper.stopped:
            wait_any(node, subs, guard, SERVICE_PERIOD, executor)
            samples = drain(power_sub, on_power)          # the samples first: a tick answers the latest
            clocks = drain(self.sub, self.on_clock)
            # the executor's turn just after a tick (or in a quiet spell): never between a sample and
            # its /clock, where it would delay the tick by its length
            if (clocks or not samples) and slow.due():
                service_executor(executor, rounds=2)
