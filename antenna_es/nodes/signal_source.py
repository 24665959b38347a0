"""``signal_source``: the signal-source emulator: where the satellite / beacon is.

Publishes the source direction (``/signal_source/direction``,
geometry_msgs/Vector3Stamped, unit vector in the base frame) at ``rate_hz``,
once at start and at once on every change; reliable and transient-local, so a
late subscriber (the plant) gets the current direction immediately.

Static source (:class:`antenna_es.core.source.SourceParams`), given as
``theta`` = (θ1 zenith, θ2 azimuth) rad or as ``direction`` (any non-zero
vector, normalised; ``[0, 0, 0]`` = not given).  At start ``direction`` wins
when given; live, the parameter set last wins.
"""
from __future__ import annotations

import math
import sys
from typing import Any

import numpy as np
from geometry_msgs.msg import Vector3Stamped

from antenna_es.core.geometry import direction_to_angles
from antenna_es.core.source import SourceParams
from antenna_es.nodes._common import ParamNode, LATCHED_QOS, Diagnostics, Param, ParamSet, Stopper, check_config, run_node

_D = SourceParams()
PARAMS = [
    Param('theta', [float(v) for v in _D.theta], 'source angles (θ1 zenith, θ2 azimuth), as the joint angles '
          'that point at it', 'rad', read_only=False, length=2),
    Param('direction', [0.0, 0.0, 0.0], 'source direction in the base frame (normalised; [0, 0, 0]: use theta)',
          read_only=False, length=3),
    Param('rate_hz', 50.0, 'publish rate of the direction (node clock)', 'Hz', low=0.0, low_open=True),
    Param('frame_id', 'base', 'frame of the direction (the base frame I, J, K)'),
]


def _is_zero(vec: list[float]) -> bool:
    return all(v == 0.0 for v in vec)


class SignalSource(ParamNode):
    def __init__(self, stopper: Stopper) -> None:
        super().__init__('signal_source')
        self.params = ParamSet(self, PARAMS, check=self._check, apply=self._apply)
        v = self.params.values
        self.source = self._source(v['theta'], v['direction'], use_direction=not _is_zero(v['direction']))
        self.pub = self.create_publisher(Vector3Stamped, '/signal_source/direction', LATCHED_QOS)
        self.msg = Vector3Stamped()
        self.msg.header.frame_id = v['frame_id']
        self.published = 0
        self.diag = Diagnostics(self, self._status)
        self.timer = self.create_timer(1.0 / v['rate_hz'], self.publish)
        self.publish()
        th = self.source.angles_at(0.0)
        self.get_logger().info(f'static source on {self.pub.topic_name} at {v["rate_hz"]:g} Hz: '
                               f'θ = ({th[0]:.4f}, {th[1]:.4f}) rad, direction {self._dir_text()}')

    @staticmethod
    def _source(theta: list[float], direction: list[float], use_direction: bool) -> SourceParams:
        if use_direction:
            return SourceParams(theta=None, direction=tuple(direction))
        return SourceParams(theta=tuple(theta))

    def _check(self, changes: dict[str, Any], v: dict[str, Any]) -> str | None:
        if 'direction' in changes and not _is_zero(changes['direction']):
            return check_config(lambda: self._source(v['theta'], changes['direction'], True))
        if not changes and not _is_zero(v['direction']):
            return check_config(lambda: self._source(v['theta'], v['direction'], True))
        return check_config(lambda: self._source(v['theta'], v['direction'], False))

    def _apply(self, changes: dict[str, Any]) -> None:
        v = self.params.values
        if 'direction' in changes and not _is_zero(changes['direction']):
            self.source = self._source(v['theta'], changes['direction'], True)
        elif 'theta' in changes or 'direction' in changes:
            self.source = self._source(v['theta'], v['direction'], False)
        else:
            return
        self.publish()
        th = self.source.angles_at(0.0)
        self.get_logger().info(f'source now at θ = ({th[0]:.4f}, {th[1]:.4f}) rad, direction {self._dir_text()}')

    def _dir_text(self) -> str:
        d = self.source.direction_at(0.0)
        return f'({d[0]:.4f}, {d[1]:.4f}, {d[2]:.4f})'

    def publish(self) -> None:
        d = self.source.direction_at(self.get_clock().now().nanoseconds * 1e-9)
        m = self.msg
        m.header.stamp = self.get_clock().now().to_msg()
        m.vector.x, m.vector.y, m.vector.z = float(d[0]), float(d[1]), float(d[2])
        self.pub.publish(m)
        self.published += 1

    def _status(self) -> tuple[int, str, dict[str, Any]]:
        th = direction_to_angles(self.source.direction_at(0.0))
        return Diagnostics.OK, 'static source', {'theta': f'{th[0]:.6f} {th[1]:.6f}',
                                                'direction': self._dir_text(), 'published': self.published}


def main(args: list[str] | None = None) -> int:
    return run_node(SignalSource, args)


if __name__ == '__main__':
    sys.exit(main())
