"""``/diagnostics``: one DiagnosticStatus per node, about once a second of wall time."""
from __future__ import annotations

from typing import Any, Callable, Mapping

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

__all__ = ['Diagnostics']


class Diagnostics:
    """Publishes ``status() -> (level, message, {key: value})`` for ``node`` every ``period`` s (steady
    clock, so it runs with sim time paused too); level is OK / WARN / ERROR, or core's 0 / 1 / 2."""

    OK = DiagnosticStatus.OK
    WARN = DiagnosticStatus.WARN
    ERROR = DiagnosticStatus.ERROR

    def __init__(self, node: Node, status: Callable[[], tuple[int, str, Mapping[str, Any]]],
                 period: float = 1.0) -> None:
        self.node = node
        self._status = status
        self.pub = node.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.timer = node.create_timer(period, self.publish, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._hw = f'{node.get_namespace().rstrip("/")}/{node.get_name()}'

    def publish(self, status: tuple[int, str, Mapping[str, Any]] | None = None) -> None:
        """Publish ``status`` (default: the node's current one)."""
        level, message, values = status if status is not None else self._status()
        if isinstance(level, int):                 # core's 0/1/2 (the message field is a byte)
            level = bytes([level])
        msg = DiagnosticStatus(level=level, name=f'antenna_es: {self._hw}', message=message, hardware_id=self._hw)
        msg.values = [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]
        arr = DiagnosticArray(status=[msg])
        arr.header.stamp = self.node.get_clock().now().to_msg()
        self.pub.publish(arr)
