"""CDR bytes of the lockstep hot path's messages, packed and read with :mod:`struct`.

rclpy converts a message object to C and then to CDR on every ``publish``
(microseconds a JointState) and back on every take.  The nodes'
hot-path messages have a fixed layout (fixed joint names, two torques), so
they are packed once into a :class:`struct.Struct` and published as bytes
(``Publisher.publish`` takes serialized messages).  Incoming messages are read
from their CDR when they have the expected layout; anything else (another
encoding, a command with a layout or the wrong length) returns None and the
caller deserializes it with rclpy, so nothing is lost.

Layout: XCDR1 little endian as ROS 2 publishes it: a 4-byte encapsulation
header (``00 01 00 00``), then the fields, each aligned to its size relative
to the byte after the header (a sequence's elements are aligned only when it
is not empty).  ``test/test_wire.py`` checks every packer against
``rclpy.serialization.serialize_message`` and every reader against
``deserialize_message``.
"""
from __future__ import annotations

import importlib
import math
import struct
from typing import Any, Sequence

from antenna_es.errors import ConfigError

__all__ = ['CDR_LE', 'FLOAT64', 'JointStateWire', 'joint_values', 'message_class', 'pack_float64', 'pack_pair',
           'read_clock', 'read_float64', 'read_pair']

CDR_LE = b'\x00\x01\x00\x00'           # encapsulation: plain CDR, little endian

FLOAT64 = struct.Struct('<4sd')        # std_msgs/Float64
#: std_msgs/Float64MultiArray with an empty layout and two values:
#: dim count 0, data_offset, data count 2, 4 pad bytes, two doubles
_PAIR = struct.Struct('<4sIII4xdd')
_CLOCK = struct.Struct('<4siI')          # rosgraph_msgs/Clock: builtin_interfaces/Time sec, nanosec


def pack_float64(value: float) -> bytes:
    return FLOAT64.pack(CDR_LE, value)


def read_float64(raw: bytes) -> float | None:
    """``data`` of a little-endian std_msgs/Float64, else None (deserialize it instead)."""
    try:                                   # (one unpack, no separate length check: the hot path)
        head, value = FLOAT64.unpack(raw)
    except struct.error:                   # not 12 bytes
        return None
    return value if head == CDR_LE else None


def read_clock(raw: bytes) -> float | None:
    """``clock`` of a little-endian rosgraph_msgs/Clock in s, else None (deserialize it instead)."""
    try:
        head, sec, nanosec = _CLOCK.unpack(raw)
    except struct.error:
        return None
    return sec + nanosec * 1e-9 if head == CDR_LE else None


def pack_pair(a: float, b: float) -> bytes:
    """std_msgs/Float64MultiArray ``data = [a, b]`` with an empty layout."""
    return _PAIR.pack(CDR_LE, 0, 0, 2, a, b)


def read_pair(raw: bytes) -> tuple[float, float] | None:
    """``data`` of a little-endian Float64MultiArray with no layout dimensions and two values, else None
    (``data_offset`` is not applied: like the full message's ``data`` field, the two values are [τ1, τ2])."""
    try:
        head, dims, _, count, a, b = _PAIR.unpack(raw)
    except struct.error:                   # another length: another layout
        return None
    if head != CDR_LE or dims != 0 or count != 2:
        return None
    return a, b


class JointStateWire:
    """sensor_msgs/JointState with fixed joint names and frame_id, packed per sample.

    Between the stamp and the three value arrays everything is constant
    (frame_id, names, counts, padding): those bytes are computed once and
    handed to one :class:`struct.Struct` with the values.
    """

    def __init__(self, names: Sequence[str], frame_id: str = '') -> None:
        self.n = n = len(names)
        offset = 8                                   # after the header: stamp sec, nanosec
        blobs: list[bytes] = []
        blob = bytearray()

        def u32(value: int) -> None:
            nonlocal offset
            pad = -offset % 4
            blob.extend(b'\x00' * pad + struct.pack('<I', value))
            offset += pad + 4

        def string(text: str) -> None:
            nonlocal offset
            data = text.encode() + b'\x00'
            u32(len(data))
            blob.extend(data)
            offset += len(data)

        string(frame_id)
        u32(n)
        for name in names:
            string(name)
        for _ in range(3):                           # position, velocity, effort
            u32(n)
            if n:
                pad = -offset % 8
                blob.extend(b'\x00' * pad)
                offset += pad + 8 * n
                blobs.append(bytes(blob))
                blob.clear()
        self._blobs = blobs
        self._tail = bytes(blob)                     # counts of the empty arrays when n == 0
        fmt = '<4siI' + ''.join(f'{len(b)}s{n}d' for b in blobs) + f'{len(self._tail)}s'
        self._struct = struct.Struct(fmt)
        self.size = self._struct.size

    def pack(self, sec: int, nanosec: int, position: Sequence[float], velocity: Sequence[float],
             effort: Sequence[float]) -> bytes:
        b = self._blobs
        if not b:
            return self._struct.pack(CDR_LE, sec, nanosec, self._tail)
        return self._struct.pack(CDR_LE, sec, nanosec, b[0], *position, b[1], *velocity, b[2], *effort,
                                 self._tail)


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


def joint_values(msg: Any, joints: Sequence[str]) -> tuple[list[float], list[float]] | None:
    """Positions and velocities of ``joints`` in a sensor_msgs/JointState, matched by name (in order
    when the message names none); None when a joint is not in it.  A value it lacks is NaN."""
    names = list(msg.name)
    if names and not all(j in names for j in joints):
        return None
    idx = [names.index(j) for j in joints] if names else list(range(len(joints)))

    def pick(values: Sequence[float]) -> list[float]:
        return [float(values[i]) if i < len(values) else math.nan for i in idx]
    return pick(msg.position), pick(msg.velocity)


def read_power(raw: bytes, stamped: bool) -> tuple[float, float | None]:
    """``(power, stamp s or None)`` of a /received_power (Float64) or, ``stamped``, a
    /received_power_stamped (PointStamped: point.x, header.stamp) message's CDR bytes."""
    from rclpy.serialization import deserialize_message
    if stamped:
        from geometry_msgs.msg import PointStamped
        msg = deserialize_message(raw, PointStamped)
        return msg.point.x, msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
    p = read_float64(raw)
    if p is None:                      # not the plain little-endian layout: through rclpy
        from std_msgs.msg import Float64
        p = deserialize_message(raw, Float64).data
    return p, None


class StampedPower:
    """``/received_power_stamped`` (geometry_msgs/PointStamped): ``point.x`` = power, ``header.stamp`` =
    when it was measured, in sim time (``sim_stamps``) or on ``node``'s clock as long ago."""

    def __init__(self, node, qos, sim_stamps: bool, real_time_factor: float = 1.0) -> None:
        from geometry_msgs.msg import PointStamped
        self.node, self.sim_stamps, self.rtf = node, sim_stamps, real_time_factor
        self.pub = node.create_publisher(PointStamped, '/received_power_stamped', qos)
        self.msg = PointStamped()

    def publish(self, p: float, measured_at: float, now_sim: float) -> None:
        from rclpy.duration import Duration

        from antenna_es.nodes.runtime import stamp_from_seconds
        msg = self.msg
        msg.point.x = p
        if self.sim_stamps:
            stamp_from_seconds(msg.header.stamp, measured_at)
        else:
            ago = Duration(seconds=(now_sim - measured_at) / self.rtf)
            msg.header.stamp = (self.node.get_clock().now() - ago).to_msg()
        self.pub.publish(msg)
