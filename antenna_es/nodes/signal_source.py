"""``signal_source``: the signal-source emulator: where the satellite / beacon is.

Publishes the source direction (``/signal_source/direction``,
geometry_msgs/Vector3Stamped, unit vector in the base frame) at ``rate_hz``,
once at start and at once on every change; reliable and transient-local, so a
late subscriber (the plant) gets the current direction immediately.

Motion (:class:`antenna_es.core.source.SourceParams`, ``motion``): ``static``,
``drift`` (``drift_rate``), ``step`` (``steps``), ``leo_pass``
(``peak_elevation``, ``pass_azimuth``, ``pass_duration``, ``pass_peak_time``),
``waypoints`` (``waypoints`` inline or ``waypoints_file``) or ``tle`` (``tle_file``,
``satellite``, ``site``, ``start_utc``, ``i_azimuth_deg``: a satellite on its orbit
through SGP4, t = 0 at ``start_utc``), all live; every change is validated by
building the SourceParams (a bad one answers ``successful=False`` with its reason
and changes nothing).  The base angles are
``theta`` = (θ1 zenith, θ2 azimuth) rad or ``direction`` (any non-zero vector,
normalised; ``[0, 0, 0]`` = not given).  At start ``direction`` wins when
given; live, the parameter set last wins.

Beacon effects (:class:`antenna_es.core.beacon.Beacon`, seeded by ``seed``):
``fading_depth_db``, ``fading_corr_time``, ``dropouts``, all live.  Published
beside the direction (same stamp, same time t):

* ``/signal_source/level`` (std_msgs/Float64): the beacon's dB offset; in a
  dropout (no signal) :data:`DROPOUT_DB` = −1000 dB, which plant_simulator
  treats as "no signal" (−inf dB: only its noise floor and noise remain);
* ``/signal_source/angles`` (geometry_msgs/Vector3Stamped): the source's
  (θ1, θ2) as x, y (z = 0), for analysis.

Time t of the motion and the beacon: the node clock (sim time with
``use_sim_time``, as in the SIL; without it seconds since the node started),
or with ``publish_on_clock`` the time of each ``/clock`` message.
``publish_on_clock``: publish once per ``/clock`` message, at that message's
time, instead of at ``rate_hz``: with plant_simulator ``source_sync:=true`` in
lockstep the plant then measures sample k with the direction and level of t_k
exactly (the loop of :func:`antenna_es.core.loop.simulate`).
"""
from __future__ import annotations

import math
import sys
from typing import Any

import numpy as np
import yaml
from geometry_msgs.msg import Vector3Stamped
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64

from antenna_es.core.beacon import DROPOUT_DB, Beacon, BeaconParams
from antenna_es.core.geometry import direction_to_angles
from antenna_es.core.source import SourceParams
from antenna_es.errors import ConfigError
from antenna_es.nodes.diagnostics import Diagnostics
from antenna_es.nodes.params import ParamNode, ParamSet, check_config
from antenna_es.nodes.qos import LOCKSTEP_QOS
from antenna_es.nodes.rclpy_private import FastTake, service_executor
from antenna_es.nodes.runtime import SERVICE_PERIOD, Stopper, WallRate, exit_process, run_node, seconds_from_stamp
from antenna_es.nodes.specs import SIGNAL_SOURCE as PARAMS

#: Direction, level, angles: reliable and transient-local (a late subscriber gets the current
#: state at once), 100 deep so a recorder briefly behind a per-tick (500 Hz) source loses nothing.
SOURCE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)



def _is_zero(vec: list[float]) -> bool:
    return all(v == 0.0 for v in vec)


def parse_rows(name: str, text: str, width: int) -> tuple:
    """Parameter text (YAML rows ``[[a, b, ...], ...]`` or a flat list) → rows of ``width`` numbers."""
    if not text.strip():
        return ()
    allowed = (f"it must be YAML rows of {width} numbers (e.g. [[{', '.join(['1.0'] * width)}]]), "
               f'a flat list of a multiple of {width} numbers, or "" for none')
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError:
        raise ConfigError(f"parameter '{name}' = {text!r} is not valid YAML; {allowed}") from None
    try:
        arr = np.asarray(data, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"parameter '{name}' = {text!r}: {allowed}") from None
    if arr.size == 0 and arr.ndim <= 2:
        return ()
    if arr.ndim == 1 and arr.size % width == 0:
        arr = arr.reshape(-1, width)
    if arr.ndim != 2 or arr.shape[1] != width or not np.all(np.isfinite(arr)):
        raise ConfigError(f"parameter '{name}' = {text!r}: {allowed} (finite)")
    return tuple(map(tuple, arr.tolist()))


def build_source(v: dict[str, Any], use_direction: bool) -> SourceParams:
    """The :class:`SourceParams` of parameter values ``v`` (raises ConfigError with the reason)."""
    kwargs: dict[str, Any] = dict(
        motion=v['motion'], drift_rate=tuple(v['drift_rate']), steps=parse_rows('steps', v['steps'], 3),
        peak_elevation=float(v['peak_elevation']), pass_azimuth=float(v['pass_azimuth']),
        pass_duration=float(v['pass_duration']), pass_peak_time=float(v['pass_peak_time']),
        waypoints=parse_rows('waypoints', v['waypoints'], 3), waypoints_file=v['waypoints_file'] or None,
        tle_file=v['tle_file'] or None, satellite=v['satellite'] or None, site=tuple(v['site']),
        start_utc=v['start_utc'] or None, i_azimuth_deg=float(v['i_azimuth_deg']))
    if use_direction:
        return SourceParams(theta=None, direction=tuple(v['direction']), **kwargs)
    return SourceParams(theta=tuple(v['theta']), **kwargs)


def build_beacon(v: dict[str, Any]) -> BeaconParams:
    return BeaconParams(fading_depth_db=float(v['fading_depth_db']), fading_corr_time=float(v['fading_corr_time']),
                        dropouts=parse_rows('dropouts', v['dropouts'], 2))


class SignalSource(ParamNode):
    def __init__(self, stopper: Stopper) -> None:
        super().__init__('signal_source')
        self.params = ParamSet(self, PARAMS, check=self._check, apply=self._apply)
        v = self.params.values
        self.use_direction = not _is_zero(v['direction'])
        self.source = build_source(v, self.use_direction)
        self.beacon = Beacon(build_beacon(v), int(v['seed']))
        sim = bool(self.get_parameter('use_sim_time').value)
        self.t0_ns = 0 if sim else self.get_clock().now().nanoseconds   # wall clock: t from the node's start
        self.pub = self.create_publisher(Vector3Stamped, '/signal_source/direction', SOURCE_QOS)
        self.level_pub = self.create_publisher(Float64, '/signal_source/level', SOURCE_QOS)
        self.angles_pub = self.create_publisher(Vector3Stamped, '/signal_source/angles', SOURCE_QOS)
        self.msg = Vector3Stamped()
        self.msg.header.frame_id = v['frame_id']
        self.angles_msg = Vector3Stamped()
        self.angles_msg.header.frame_id = v['frame_id']
        self.level_msg = Float64()
        self.published = 0
        self.t = 0.0
        self.level = 0.0
        self.diag = Diagnostics(self, self._status)
        if v['publish_on_clock']:
            self.timer = None
            self.clock_sub = self.create_subscription(Clock, '/clock', self.on_clock, LOCKSTEP_QOS)
            how = f'once per {self.clock_sub.topic_name} message'
        else:
            self.timer = self.create_timer(1.0 / v['rate_hz'], self.publish)
            how = f'at {v["rate_hz"]:g} Hz'
        self.publish()
        self.get_logger().info(f'{self.source.motion} source on {self.pub.topic_name} (+ {self.level_pub.topic_name}, '
                               f'{self.angles_pub.topic_name}) {how}: {self._text()}')

    def _use_direction(self, changes: dict[str, Any], v: dict[str, Any]) -> bool:
        """Whether the base angles come from ``direction``: the one of theta/direction set last wins."""
        if 'direction' in changes:
            return not _is_zero(changes['direction'])
        if 'theta' in changes:
            return False
        current = getattr(self, 'use_direction', None)          # None: the check at start
        return not _is_zero(v['direction']) if current is None else current

    def _check(self, changes: dict[str, Any], v: dict[str, Any]) -> str | None:
        return (check_config(lambda: build_source(v, self._use_direction(changes, v)))
                or check_config(lambda: build_beacon(v)))

    def _apply(self, changes: dict[str, Any]) -> None:
        v = self.params.values
        self.use_direction = self._use_direction(changes, v)
        self.source = build_source(v, self.use_direction)
        beacon = build_beacon(v)
        if beacon != self.beacon.params:
            self.beacon.params = beacon           # the fading state carries on
        self.publish()
        self.get_logger().info(f'source now: {self._text()}')

    def _text(self) -> str:
        th = self.source.angles_at(self.t)
        d = self.source.direction_at(self.t)
        b = self.beacon.params
        beacon = (f'; beacon fading {b.fading_depth_db:g} dB / {b.fading_corr_time:g} s, '
                  f'{len(b.dropouts)} dropout(s)' if b.active else '')
        return (f'{self.source.motion} at t = {self.t:.3f} s: θ = ({th[0]:.4f}, {th[1]:.4f}) rad, direction '
                f'({d[0]:.4f}, {d[1]:.4f}, {d[2]:.4f}){beacon}')

    def on_clock(self, msg: Clock) -> None:
        self.publish(msg.clock)

    def run(self, executor: Any, stopper: Stopper) -> None:
        """Spin; with publish_on_clock take each /clock message straight from its subscription
        (the lockstep hot path: an executor round per tick would double the plant's wait)."""
        if self.timer is not None:
            while not stopper.stopped:
                executor.spin_once(timeout_sec=0.1)
            return
        guard = self.create_guard_condition(lambda: None)
        stopper.attach(guard)
        fast = FastTake(self, self.clock_sub, guard, executor)
        slow = WallRate(SERVICE_PERIOD)
        while not stopper.stopped:
            msg = fast.take(0.02)
            if msg is not None:
                self.on_clock(msg)
            if msg is None or slow.due():
                service_executor(executor)

    def publish(self, stamp: Any = None) -> None:
        """Level, angles, then direction of time t (``stamp``, a /clock time, or the node clock now)."""
        if stamp is None:
            now = self.get_clock().now()
            stamp = now.to_msg()
            t = (now.nanoseconds - self.t0_ns) * 1e-9
        else:
            t = seconds_from_stamp(stamp)                 # a /clock time is the simulation time
        self.t = t
        d = self.source.direction_at(t)
        level = self.beacon.level_db(t)
        self.level = level
        self.level_msg.data = float(level) if math.isfinite(level) else DROPOUT_DB
        self.level_pub.publish(self.level_msg)
        th = direction_to_angles(d)
        a = self.angles_msg
        a.header.stamp = stamp
        a.vector.x, a.vector.y, a.vector.z = float(th[0]), float(th[1]), 0.0
        self.angles_pub.publish(a)
        m = self.msg
        m.header.stamp = stamp
        m.vector.x, m.vector.y, m.vector.z = float(d[0]), float(d[1]), float(d[2])
        self.pub.publish(m)
        self.published += 1

    def _status(self) -> tuple[int, str, dict[str, Any]]:
        th = self.source.angles_at(self.t)
        d = self.source.direction_at(self.t)
        dropout = not math.isfinite(self.level)
        values = {'motion': self.source.motion, 't': f'{self.t:.6f}', 'theta': f'{th[0]:.6f} {th[1]:.6f}',
                  'direction': f'{d[0]:.6f} {d[1]:.6f} {d[2]:.6f}',
                  'level_db': f'{self.level:.3f}' if not dropout else 'dropout', 'published': self.published}
        if dropout:
            return Diagnostics.WARN, f'beacon dropout at t = {self.t:.3f} s (no signal)', values
        return Diagnostics.OK, f'{self.source.motion} source', values


def main(args: list[str] | None = None) -> None:
    exit_process(run_node(SignalSource, args))


if __name__ == '__main__':
    sys.exit(main())
