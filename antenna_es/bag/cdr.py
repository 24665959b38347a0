"""Vectorised CDR (little-endian XCDR1, as ROS 2 publishes it) decoding with numpy.

Every function takes ``buf`` (a uint8 array, e.g. one decompressed MCAP chunk),
``start``/``end`` (int64 arrays: where each message's CDR payload begins, with
its 4-byte encapsulation header, and ends) and decodes the same field of all
messages at once: one numpy operation per field, not per message.  That is
what makes :meth:`antenna_es.bag.reader.BagReader.read_series` fast.

Alignment follows XCDR1: relative to the byte after the encapsulation header;
a sequence's elements are aligned only when the sequence is not empty.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

__all__ = ['CdrFormatError', 'DECODERS', 'decode', 'string_data']



def byte_windows(buf: np.ndarray, size: int) -> np.ndarray:
    """A read-only (len - size + 1, size) sliding-window view of ``buf`` (no copy).

    ``byte_windows(buf, 8)[pos]`` gathers 8 bytes at each of the offsets ``pos``
    in one fancy-indexing pass; ``.view('<f8')`` then reinterprets them.
    """
    n = max(0, len(buf) - size + 1)
    return np.lib.stride_tricks.as_strided(buf, shape=(n, size), strides=(buf.strides[0], buf.strides[0]),
                                           writeable=False)


class CdrFormatError(ValueError):
    """A payload is shorter than its fields, or not little-endian CDR."""


class _Cursor:
    """Read positions of N messages in one buffer, advanced field by field."""

    def __init__(self, buf: np.ndarray, start: np.ndarray, end: np.ndarray) -> None:
        self.buf = buf
        self.win = {4: byte_windows(buf, 4), 8: byte_windows(buf, 8)}
        self.end = end
        self.origin = start + 4
        self.pos = self.origin.copy()
        if len(start):
            if np.any(end - start < 4):
                raise CdrFormatError('payload shorter than the 4-byte CDR header')
            kind = buf[start + 1]
            if np.any((buf[start] != 0) | ((kind != 1) & (kind != 3))):
                raise CdrFormatError('not little-endian CDR (encapsulation header is not 00 01)')

    def _check(self, pos: np.ndarray, size: int | np.ndarray, end: np.ndarray | None = None) -> None:
        end = self.end if end is None else end
        if np.any(pos + size > end):
            raise CdrFormatError('payload shorter than its fields')

    def align(self, n: int, mask: np.ndarray | None = None) -> None:
        rel = self.pos - self.origin
        aligned = self.origin + ((rel + (n - 1)) & ~(n - 1))
        self.pos = aligned if mask is None else np.where(mask, aligned, self.pos)

    def _gather(self, pos: np.ndarray, size: int, dtype: str) -> np.ndarray:
        return self.win[size][pos].view(dtype).reshape(len(pos))

    def u32(self, mask: np.ndarray | None = None) -> np.ndarray:
        self.align(4, mask)
        pos = self.pos if mask is None else self.pos[mask]
        self._check(pos, 4, None if mask is None else self.end[mask])
        value = self._gather(pos, 4, '<u4').astype(np.int64)
        if mask is None:
            self.pos = self.pos + 4
        else:
            self.pos = np.where(mask, self.pos + 4, self.pos)
        return value

    def i32(self) -> np.ndarray:
        self.align(4)
        self._check(self.pos, 4)
        value = self._gather(self.pos, 4, '<i4').astype(np.int64)
        self.pos = self.pos + 4
        return value

    def f64(self) -> np.ndarray:
        self.align(8)
        self._check(self.pos, 8)
        value = self._gather(self.pos, 8, '<f8')
        self.pos = self.pos + 8
        return value

    def skip_string(self, mask: np.ndarray | None = None) -> None:
        """Skip one ``string`` (uint32 length incl. NUL, then the bytes)."""
        length = self.u32(mask)
        if mask is None:
            self._check(self.pos, length)
            self.pos = self.pos + length
        else:
            full = np.zeros(len(self.pos), dtype=np.int64)
            full[mask] = length
            self._check(self.pos, full)
            self.pos = self.pos + full

    def skip_string_seq(self) -> None:
        count = self.u32()
        for j in range(int(count.max(initial=0))):
            self.skip_string(count > j)

    def time_ns(self) -> np.ndarray:
        """``builtin_interfaces/Time`` -> int64 ns."""
        sec = self.i32()
        nanosec = self.u32()
        return sec * 1_000_000_000 + nanosec

    def f64_seq(self) -> np.ndarray:
        """``float64[]`` -> (N, k) array; NaN-padded to the longest when lengths differ."""
        count = self.u32()
        n = len(count)
        if n == 0:
            return np.zeros((0, 0))
        self.align(8, count > 0)
        kmax = int(count.max())
        self._check(self.pos, count * 8)
        if kmax == 0:
            return np.zeros((n, 0))
        idx = (self.pos[:, None] + 8 * np.arange(kmax, dtype=np.int64)[None, :])
        if int(count.min()) == kmax:
            out = self.win[8][idx].view('<f8').reshape(n, kmax)
        else:
            valid = np.arange(kmax)[None, :] < count[:, None]
            out = np.full((n, kmax), np.nan)
            out[valid] = self.win[8][idx[valid]].view('<f8').reshape(-1)
        self.pos = self.pos + count * 8
        return out

    def header(self) -> np.ndarray:
        """``std_msgs/Header``: stamp as int64 ns; frame_id skipped."""
        stamp = self.time_ns()
        self.skip_string()
        return stamp


class _NotUniform(Exception):
    """The messages do not share one layout; use the general cursor."""


class _UniformCursor:
    """Same API as :class:`_Cursor` for N messages of one length and one layout.

    The payloads are gathered once into an (N, L) byte matrix; every field is
    then a strided column of it at an offset computed once (all sequence
    counts and string lengths are checked to be equal across the messages).
    """

    def __init__(self, buf: np.ndarray, start: np.ndarray, length: int) -> None:
        if length < 4:
            raise CdrFormatError('payload shorter than the 4-byte CDR header')
        self.rows = byte_windows(buf, length)[start]
        self.n = len(start)
        self.length = length
        kind = self.rows[:, 1]
        if np.any((self.rows[:, 0] != 0) | ((kind != 1) & (kind != 3))):
            raise CdrFormatError('not little-endian CDR (encapsulation header is not 00 01)')
        self.pos = 4

    def _column(self, dtype: str, shape: tuple[int, ...] = (), strides: tuple[int, ...] = ()) -> np.ndarray:
        size = np.dtype(dtype).itemsize * int(np.prod(shape or (1,)))
        if self.pos + size > self.length:
            raise CdrFormatError('payload shorter than its fields')
        col = np.ndarray(shape=(self.n, *shape), dtype=dtype, buffer=self.rows, offset=self.pos,
                         strides=(self.length, *strides))
        return col

    def align(self, n: int, mask: np.ndarray | None = None) -> None:
        if mask is None or bool(mask[0]):
            self.pos = 4 + ((self.pos - 4 + (n - 1)) & ~(n - 1))

    def _uniform_u32(self) -> int:
        self.align(4)
        col = self._column('<u4')
        value = int(col[0])
        if np.any(col != value):
            raise _NotUniform
        self.pos += 4
        return value

    def u32(self, mask: np.ndarray | None = None) -> np.ndarray:
        if mask is not None and not bool(mask[0]):
            return np.zeros(0, dtype=np.int64)
        return np.full(self.n, self._uniform_u32(), dtype=np.int64)

    def i32(self) -> np.ndarray:
        self.align(4)
        value = self._column('<i4').astype(np.int64)
        self.pos += 4
        return value

    def f64(self) -> np.ndarray:
        self.align(8)
        value = np.ascontiguousarray(self._column('<f8'))
        self.pos += 8
        return value

    def skip_string(self, mask: np.ndarray | None = None) -> None:
        if mask is not None and not bool(mask[0]):
            return
        length = self._uniform_u32()          # (advances self.pos past the length field)
        self.pos += length

    def skip_string_seq(self) -> None:
        for _ in range(self._uniform_u32()):
            self.skip_string()

    def time_ns(self) -> np.ndarray:
        sec = self.i32()
        self.align(4)
        nanosec = self._column('<u4').astype(np.int64)
        self.pos += 4
        return sec * 1_000_000_000 + nanosec

    def f64_seq(self) -> np.ndarray:
        count = self._uniform_u32()
        if count == 0:
            return np.zeros((self.n, 0))
        self.align(8)
        out = np.ascontiguousarray(self._column('<f8', (count,), (8,)))
        self.pos += 8 * count
        return out

    def header(self) -> np.ndarray:
        stamp = self.time_ns()
        self.skip_string()
        return stamp


def _float64(c: _Cursor) -> dict[str, np.ndarray]:
    return {'data': c.f64()}


def _float64_multi_array(c: _Cursor) -> dict[str, np.ndarray]:
    ndim = c.u32()
    for j in range(int(ndim.max(initial=0))):
        mask = ndim > j
        c.skip_string(mask)
        c.u32(mask)
        c.u32(mask)
    c.u32()                         # data_offset
    return {'data': c.f64_seq()}


def _joint_state(c: _Cursor) -> dict[str, np.ndarray]:
    stamp = c.header()
    c.skip_string_seq()
    return {'stamp_ns': stamp, 'stamp': stamp * 1e-9, 'position': c.f64_seq(), 'velocity': c.f64_seq(),
            'effort': c.f64_seq()}


def _vector3_stamped(c: _Cursor) -> dict[str, np.ndarray]:
    stamp = c.header()
    x, y, z = c.f64(), c.f64(), c.f64()
    return {'stamp_ns': stamp, 'stamp': stamp * 1e-9, 'vector': np.stack([x, y, z], axis=-1)}


def _point_stamped(c: _Cursor) -> dict[str, np.ndarray]:
    stamp = c.header()
    x, y, z = c.f64(), c.f64(), c.f64()
    return {'stamp_ns': stamp, 'stamp': stamp * 1e-9, 'point': np.stack([x, y, z], axis=-1)}


def _clock(c: _Cursor) -> dict[str, np.ndarray]:
    clock = c.time_ns()
    return {'clock_ns': clock, 'clock': clock * 1e-9}


#: Message type -> decoder of all of a buffer's messages of that type.
DECODERS: dict[str, Callable[[_Cursor], dict[str, np.ndarray]]] = {
    'std_msgs/msg/Float64': _float64,
    'std_msgs/msg/Float64MultiArray': _float64_multi_array,
    'sensor_msgs/msg/JointState': _joint_state,
    'geometry_msgs/msg/Vector3Stamped': _vector3_stamped,
    'geometry_msgs/msg/PointStamped': _point_stamped,
    'rosgraph_msgs/msg/Clock': _clock,
}


def decode(msgtype: str, buf: np.ndarray, start: np.ndarray, end: np.ndarray) -> dict[str, np.ndarray]:
    """Decode the messages ``buf[start[i]:end[i]]`` of ``msgtype`` (a key of :data:`DECODERS`).

    Messages of one length and one layout (the usual case: same joint names,
    same array sizes) take the one-gather path; others the per-field cursor.
    Raises :class:`CdrFormatError` for payloads that do not fit the type.
    """
    start = np.asarray(start, np.int64)
    end = np.asarray(end, np.int64)
    decoder = DECODERS[msgtype]
    if len(start):
        length = end - start
        if int(length.min()) == int(length.max()):
            try:
                return decoder(_UniformCursor(buf, start, int(length[0])))  # type: ignore[arg-type]
            except _NotUniform:
                pass
    return decoder(_Cursor(buf, start, end))


def joint_names(payload: bytes) -> list[str]:
    """The ``name`` list of one CDR ``sensor_msgs/msg/JointState`` (plain Python, one message)."""
    import struct
    origin = 4

    def u32(pos: int) -> tuple[int, int]:
        pos = origin + ((pos - origin + 3) & ~3)
        return struct.unpack_from('<I', payload, pos)[0], pos + 4

    pos = origin + 8
    length, pos = u32(pos)
    pos += length
    count, pos = u32(pos)
    names = []
    for _ in range(count):
        length, pos = u32(pos)
        names.append(payload[pos:pos + length - 1].decode())
        pos += length
    return names


def string_data(payload: bytes) -> str:
    """The ``data`` of one CDR ``std_msgs/msg/String`` (plain Python, one message)."""
    import struct
    if len(payload) < 8 or payload[1] not in (0, 1):
        raise CdrFormatError(f'not a CDR std_msgs/msg/String: {len(payload)} bytes, header {payload[:4].hex()}')
    length = struct.unpack_from('<I' if payload[1] == 1 else '>I', payload, 4)[0]
    if length < 1 or 8 + length > len(payload):
        raise CdrFormatError(f'CDR string of {length} bytes in a {len(payload)}-byte std_msgs/msg/String')
    try:
        return payload[8:8 + length - 1].decode()
    except UnicodeDecodeError:
        raise CdrFormatError('std_msgs/msg/String data is not UTF-8') from None
