"""Write rosbag2 (Jazzy) bags with the MCAP storage plugin's layout.

A bag is a directory ``<dir>/`` holding ``metadata.yaml`` and ``<dir>_0.mcap``.
The MCAP file has profile ``ros2``, one ``ros2msg`` schema per message type
(full dependency text, see :mod:`antenna_es.bag.schemas`), one ``cdr`` channel per
topic with ``offered_qos_profiles`` and ``topic_type_hash`` metadata, zstd
chunks of 768 KiB (the defaults of rosbag2's MCAP writer), message indexes,
chunk indexes, statistics and the ``rosbag2`` metadata record.

Crash safety: ``metadata.yaml`` is written when the bag opens (rewritten at
close), the MCAP header is on disk at once and every finished chunk is handed
to the OS unbuffered, so a recorder killed with SIGKILL leaves everything up to
the last completed chunk for ``antenna-es bag recover``.  Memory stays bounded
by one chunk.
"""
from __future__ import annotations

import io
import os
import struct
import sys
from array import array
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, Callable, Mapping, Sequence

import yaml
from mcap._chunk_builder import ChunkBuilder
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import Statistics
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter

from antenna_es import __version__
from antenna_es.bag.errors import BagError
from antenna_es.bag.schemas import dump_yaml, full_msg_definition, normalize_qos, qos_profiles_yaml, type_hash

__all__ = ['BagWriter', 'DEFAULT_CHUNK_SIZE', 'ROS_DISTRO', 'TopicSpec', 'metadata_yaml']

#: rosbag2's MCAP writer default chunk size (mcap C++ ``McapWriterOptions``), bytes.
DEFAULT_CHUNK_SIZE = 768 * 1024
ROS_DISTRO = 'jazzy'
LIBRARY = f'antenna_es {__version__} (rosbag2 mcap layout)'
_COMPRESSION = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4, '': CompressionType.NONE,
                'none': CompressionType.NONE}


#: Message record header: opcode 0x05, record length, channel id, sequence, log time, publish time.
_MESSAGE_HEADER = struct.Struct('<BQHIQQ')
_MESSAGE_FIXED = 2 + 4 + 8 + 8


class _ChunkRecords(RecordBuilder):
    """mcap's RecordBuilder, but ``end()`` keeps the same buffer object (so its bound
    ``write``/``tell`` can be cached by the per-message fast path)."""

    def end(self) -> bytes:
        data = self._buffer.getvalue()
        self._buffer.seek(0)
        self._buffer.truncate()
        return data


class _PackedIndex:
    """A MessageIndex record whose ``(log_time, offset)`` pairs live interleaved in one
    ``array('Q')``: no tuple per message, written with one ``tobytes()``."""

    __slots__ = ('channel_id', 'pairs')

    def __init__(self, channel_id: int) -> None:
        self.channel_id = channel_id
        self.pairs = array('Q')

    @property
    def records(self) -> list[tuple[int, int]]:
        pairs = self.pairs
        return list(zip(pairs[0::2], pairs[1::2]))

    def write(self, stream: RecordBuilder) -> None:       # as mcap.records.MessageIndex.write
        stream.start_record(Opcode.MESSAGE_INDEX)
        stream.write2(self.channel_id)
        stream.write4(len(self.pairs) * 8)
        if sys.byteorder == 'little':
            stream.write(self.pairs.tobytes())
        else:
            swapped = array('Q', self.pairs)
            swapped.byteswap()
            stream.write(swapped.tobytes())
        stream.finish_record()


class _FastChunkBuilder(ChunkBuilder):
    """mcap's ChunkBuilder for :meth:`McapFile.writer_for`: a message is one packed header
    plus its data appended to the chunk buffer, and its log time and offset appended to
    its channel's :class:`_PackedIndex`; message count and time range are derived when
    the chunk ends (the mcap Writer reads them only then).  The chunk, its message
    indexes and the summary come out byte for byte as mcap's own ``add_message`` makes them.
    """

    def __init__(self) -> None:
        self._indices: dict[int, _PackedIndex] = {}
        super().__init__()
        self.record_writer = _ChunkRecords()
        self.buffer: io.BytesIO = self.record_writer._buffer

    # the attributes ChunkBuilder.__init__/reset assign are derived here
    message_start_time = property(lambda self: min(min(i.pairs[0::2]) for i in self._used()),
                                  lambda self, value: None)
    message_end_time = property(lambda self: max(max(i.pairs[0::2]) for i in self._used()),
                                lambda self, value: None)
    num_messages = property(lambda self: sum(len(i.pairs) for i in self._indices.values()) // 2,
                            lambda self, value: None)
    message_indices = property(lambda self: {i.channel_id: i for i in self._used()}, lambda self, value: None)

    def _used(self) -> list[_PackedIndex]:
        """Indexes of the channels in this chunk, in order of their first message (as mcap's)."""
        return sorted((i for i in self._indices.values() if i.pairs), key=lambda i: i.pairs[1])

    def index(self, channel_id: int) -> array:
        """The (kept) array the channel's log time, offset pairs go to."""
        if channel_id not in self._indices:
            self._indices[channel_id] = _PackedIndex(channel_id)
        return self._indices[channel_id].pairs

    def add_message(self, message: Any) -> None:
        self.index(message.channel_id).extend((message.log_time, self.buffer.tell()))
        message.write(self.record_writer)

    def time_range(self) -> tuple[int, int] | None:
        if not any(i.pairs for i in self._indices.values()):
            return None
        return self.message_start_time, self.message_end_time

    def reset(self) -> None:
        for index in self._indices.values():
            del index.pairs[:]
        self.record_writer.end()


class _UnbufferedSink:
    """A write-only file whose every ``write`` reaches the OS at once (crash safety)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        self._pos = 0

    def write(self, data: bytes | bytearray | memoryview) -> int:
        view = memoryview(data)
        while view:
            written = os.write(self._fd, view)
            view = view[written:]
        self._pos += len(data)
        return len(data)

    def tell(self) -> int:
        return self._pos

    def flush(self) -> None:
        pass

    def fsync(self) -> None:
        os.fsync(self._fd)

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


@dataclass
class TopicSpec:
    """One recorded topic: its channel and what metadata.yaml says about it."""

    name: str
    msgtype: str
    type_hash: str
    offered_qos_profiles: list[dict[str, Any]]
    channel_id: int
    message_count: int = 0
    sequence: int = 0


def metadata_yaml(*, topics: Sequence[TopicSpec], file_name: str, start_ns: int, end_ns: int,
                  message_count: int, custom_data: Mapping[str, str], ros_distro: str = ROS_DISTRO) -> str:
    """The ``metadata.yaml`` text (rosbag2 version 9, storage ``mcap``)."""
    duration = max(0, end_ns - start_ns) if message_count else 0
    start = start_ns if message_count else 0
    info = {
        'version': 9,
        'storage_identifier': 'mcap',
        'duration': {'nanoseconds': duration},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': message_count,
        'topics_with_message_count': [
            {'topic_metadata': {'name': t.name, 'type': t.msgtype, 'serialization_format': 'cdr',
                                'offered_qos_profiles': [normalize_qos(p) for p in t.offered_qos_profiles],
                                'type_description_hash': t.type_hash},
             'message_count': t.message_count}
            for t in topics],
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [file_name],
        'files': [{'path': file_name, 'starting_time': {'nanoseconds_since_epoch': start},
                   'duration': {'nanoseconds': duration}, 'message_count': message_count}],
        'custom_data': dict(custom_data),
        'ros_distro': ros_distro,
    }
    return dump_yaml({'rosbag2_bagfile_information': info})


class McapFile:
    """The MCAP half of a bag (also used by recovery to rebuild a file in place)."""

    def __init__(self, path: Path, *, chunk_size: int = DEFAULT_CHUNK_SIZE, compression: str = 'zstd') -> None:
        if compression not in _COMPRESSION:
            raise BagError(f'chunk compression {compression!r} not supported; use zstd, lz4 or none')
        if chunk_size < 1:
            raise BagError(f'chunk_size {chunk_size} must be >= 1 byte')
        self.path = Path(path)
        try:
            self._sink = _UnbufferedSink(self.path)
        except FileExistsError:
            raise BagError(f'{self.path} exists already, not overwriting') from None
        except OSError as exc:
            raise BagError(f'cannot create {self.path}: {exc.strerror}') from None
        self._mcap = McapWriter(self._sink, chunk_size=chunk_size, compression=_COMPRESSION[compression])  # type: ignore[arg-type]
        self._mcap.start(profile='ros2', library=LIBRARY)
        self._schemas: dict[str, int] = {}
        self.topics: dict[str, TopicSpec] = {}
        self._chunk_size = chunk_size
        self._range: tuple[int, int] | None = None       # log times of the finished chunks
        # The fast path swaps in a faster chunk builder and keeps the summary statistics
        # itself (mcap 1.6 internals; any other layout falls back to Writer.add_message).
        self._chunk: _FastChunkBuilder | None = None
        self._slow_dirty = False
        self._writers: dict[str, Callable[[bytes, int, int], None]] = {}
        self._stats: Statistics | None = getattr(self._mcap, '_Writer__statistics', None)
        if (isinstance(getattr(self._mcap, '_Writer__chunk_builder', None), ChunkBuilder)
                and isinstance(self._stats, Statistics)):
            self._chunk = _FastChunkBuilder()
            self._mcap._Writer__chunk_builder = self._chunk     # type: ignore[attr-defined]

    @property
    def message_count(self) -> int:
        return sum(spec.message_count for spec in self.topics.values())

    def _time_range(self) -> tuple[int, int] | None:
        ranges = [r for r in (self._range, self._chunk.time_range() if self._chunk else None) if r]
        if not ranges:
            return None
        return min(r[0] for r in ranges), max(r[1] for r in ranges)

    @property
    def start_ns(self) -> int:
        """Earliest log time written, ns (0 before the first message)."""
        return (self._time_range() or (0, 0))[0]

    @property
    def end_ns(self) -> int:
        """Latest log time written, ns (0 before the first message)."""
        return (self._time_range() or (0, 0))[1]

    def add_topic(self, name: str, msgtype: str, *, offered_qos_profiles: Sequence[Mapping[str, Any]] = (),
                  type_description_hash: str | None = None, msgdef: str | None = None) -> TopicSpec:
        if name in self.topics:
            known = self.topics[name]
            if known.msgtype != msgtype:
                raise BagError(f'topic {name} already in {self.path} with type {known.msgtype}, not {msgtype}')
            return known
        if msgtype not in self._schemas:
            text = full_msg_definition(msgtype) if msgdef is None else msgdef
            self._schemas[msgtype] = self._mcap.register_schema(msgtype, 'ros2msg', text.encode())
        digest = type_hash(msgtype) if type_description_hash is None else type_description_hash
        profiles = [normalize_qos(p) for p in offered_qos_profiles]
        channel_id = self._mcap.register_channel(
            name, 'cdr', self._schemas[msgtype],
            {'offered_qos_profiles': qos_profiles_yaml(profiles), 'topic_type_hash': digest})
        spec = TopicSpec(name, msgtype, digest, profiles, channel_id)
        self.topics[name] = spec
        return spec

    def write(self, spec: TopicSpec, data: bytes, log_time: int, publish_time: int,
              sequence: int | None = None) -> None:
        if sequence is not None:
            spec.sequence = sequence - 1
        write = self._writers.get(spec.name)
        if write is None:
            write = self._writers[spec.name] = self.writer_for(spec)
        write(data, log_time, publish_time)

    def writer_for(self, spec: TopicSpec) -> Callable[[bytes, int, int], None]:
        """``write(data, log_time, publish_time)`` for ``spec``, with the next sequence number.

        The recorder's per-message path: one header pack and two buffer writes; the chunk
        is finished (compressed, written) when it exceeds ``chunk_size``.
        """
        channel_id = spec.channel_id
        if self._chunk is None:
            add_message = self._mcap.add_message

            def write_slow(data: bytes, log_time: int, publish_time: int) -> None:
                spec.sequence += 1
                add_message(channel_id, log_time, data, publish_time, spec.sequence)
                spec.message_count += 1
                self._slow_dirty = True
                self._range = (min(log_time, self._range[0]), max(log_time, self._range[1])) \
                    if self._range else (log_time, log_time)
            return write_slow
        pairs = self._chunk.index(channel_id)
        buffer = self._chunk.buffer
        tell, append, put, pack = buffer.tell, pairs.append, buffer.write, _MESSAGE_HEADER.pack
        chunk_size, finish_chunk = self._chunk_size, self._finish_chunk

        def write(data: bytes, log_time: int, publish_time: int) -> None:
            spec.sequence = sequence = spec.sequence + 1
            append(log_time)
            append(tell())
            put(pack(5, _MESSAGE_FIXED + len(data), channel_id, sequence, log_time, publish_time))
            put(data)
            spec.message_count += 1
            if tell() > chunk_size:
                finish_chunk()
        return write

    def _sync_statistics(self) -> None:
        """Bring the mcap Writer's summary statistics up to date (fast path only)."""
        if self._chunk is None or self._stats is None:
            return
        stats = self._stats
        stats.message_count = self.message_count
        for index in self._chunk._used():        # channels new in this chunk: mcap's key order
            stats.channel_message_counts.setdefault(index.channel_id, 0)
        for spec in self.topics.values():
            if spec.message_count:
                stats.channel_message_counts[spec.channel_id] = spec.message_count
        stats.message_start_time, stats.message_end_time = self._time_range() or (0, 0)

    def _finish_chunk(self) -> None:
        """Compress and write the chunk in progress (mcap Writer: chunk, message indexes)."""
        assert self._chunk is not None
        chunk_range = self._chunk.time_range()
        if chunk_range is None:
            return
        self._sync_statistics()
        self._mcap.flush()
        self._range = chunk_range if self._range is None else \
            (min(self._range[0], chunk_range[0]), max(self._range[1], chunk_range[1]))

    def flush(self) -> None:
        if self._chunk is not None:
            self._finish_chunk()
        elif self._slow_dirty:
            self._mcap.flush()
            self._slow_dirty = False

    def close(self, serialized_metadata: str, ros_distro: str = ROS_DISTRO) -> None:
        try:
            self._sync_statistics()
            self._range = self._time_range()        # finish() ends the last chunk
            self._mcap.add_metadata('rosbag2', {'serialized_metadata': serialized_metadata,
                                                'ros_distro': ros_distro})
            self._mcap.finish()
            self._sink.fsync()
        finally:
            self._sink.close()


class BagWriter:
    """Write one rosbag2 bag directory (MCAP storage); a context manager.

    >>> with BagWriter('bags/run1', custom_data={'scenario': 'paper'}) as bag:   # doctest: +SKIP
    ...     bag.add_topic('/received_power', 'std_msgs/msg/Float64')
    ...     bag.write('/received_power', cdr_bytes, log_time=t_ns)

    ``path`` must not exist (:class:`BagError` otherwise).  Times are integer
    nanoseconds since the Unix epoch.  ``chunk_size`` in bytes (uncompressed);
    ``compression`` ``'zstd'`` (rosbag2's default), ``'lz4'`` or ``'none'``.
    If the body of the ``with`` raises, the bag is still closed properly with
    what was written (a recording is worth keeping) and the exception propagates.
    """

    def __init__(self, path: str | os.PathLike[str], *, custom_data: Mapping[str, str] | None = None,
                 chunk_size: int = DEFAULT_CHUNK_SIZE, compression: str = 'zstd',
                 ros_distro: str = ROS_DISTRO) -> None:
        self.path = Path(path)
        self.chunk_size = chunk_size
        self.compression = compression
        self.ros_distro = ros_distro
        self._file: McapFile | None = None
        self._closed = False
        self._final_counts: dict[str, int] = {}
        self.custom_data: dict[str, str] = {}
        for key, value in (custom_data or {}).items():
            self.set_custom_data(key, value)

    @property
    def mcap_path(self) -> Path:
        """``<dir>/<dirname>_0.mcap``."""
        return self.path / f'{self.path.name}_0.mcap'

    @property
    def metadata_path(self) -> Path:
        return self.path / 'metadata.yaml'

    def set_custom_data(self, key: str, value: str) -> None:
        """Store ``key: value`` (both str) in metadata ``custom_data``."""
        if not isinstance(key, str) or not isinstance(value, str):
            raise BagError(f'custom_data of {self.path} takes str keys and values, not {key!r}: {value!r}')
        self.custom_data[key] = value
        if self._file is not None:
            self._write_metadata()

    def open(self) -> 'BagWriter':
        """Create the directory, the MCAP file and an initial metadata.yaml."""
        if self._file is not None or self._closed:
            raise BagError(f'{self.path} was opened already')
        if self.path.exists() or self.path.is_symlink():
            raise BagError(f'{self.path} exists already, not overwriting')
        try:
            self.path.mkdir(parents=True)
        except FileExistsError:
            raise BagError(f'{self.path} exists already, not overwriting') from None
        except OSError as exc:
            raise BagError(f'cannot create bag directory {self.path}: {exc.strerror}') from None
        self._file = McapFile(self.mcap_path, chunk_size=self.chunk_size, compression=self.compression)
        self._write_metadata()
        return self

    def _require_open(self) -> McapFile:
        if self._file is None:
            raise BagError(f'bag {self.path} is not open')
        return self._file

    def add_topic(self, topic: str, msgtype: str, *, offered_qos_profiles: Sequence[Mapping[str, Any]] = (),
                  type_description_hash: str | None = None, msgdef: str | None = None) -> None:
        """Register ``topic`` of ``msgtype`` (``pkg/msg/Type``).

        ``offered_qos_profiles``: the publishers' offered QoS (keys as in
        :func:`antenna_es.bag.schemas.normalize_qos`).  ``type_description_hash``
        and ``msgdef`` default to the installed interface files' (RIHS01 hash,
        full ``ros2msg`` text).  Adding a topic twice with the same type is a no-op.
        """
        mcap = self._require_open()
        known = topic in mcap.topics
        mcap.add_topic(topic, msgtype, offered_qos_profiles=offered_qos_profiles,
                       type_description_hash=type_description_hash, msgdef=msgdef)
        if not known:
            self._write_metadata()

    def write(self, topic: str, data: bytes, log_time: int, publish_time: int | None = None) -> None:
        """Append one CDR-serialized message.

        ``log_time``: receive time, ns since epoch; ``publish_time``: send time, ns
        (defaults to ``log_time``).
        """
        mcap = self._require_open()
        spec = mcap.topics.get(topic)
        if spec is None:
            raise BagError(f'topic {topic} was not added to {self.path} (call add_topic first)')
        log_time = int(log_time)
        mcap.write(spec, data, log_time, log_time if publish_time is None else int(publish_time))

    def message_writer(self, topic: str) -> Callable[[bytes, int, int], None]:
        """A fast ``write(data, log_time, publish_time)`` for one added ``topic`` (int ns times,
        no per-call checks): what a recorder calls per message."""
        mcap = self._require_open()
        spec = mcap.topics.get(topic)
        if spec is None:
            raise BagError(f'topic {topic} was not added to {self.path} (call add_topic first)')
        return mcap.writer_for(spec)

    def flush(self) -> None:
        """Finish the chunk in progress and hand it to the OS (bounds loss on a crash)."""
        self._require_open().flush()

    @property
    def counts(self) -> dict[str, int]:
        """Messages written per topic (so far, or in total once closed)."""
        if self._file is None:
            return dict(self._final_counts)
        return {name: spec.message_count for name, spec in self._file.topics.items()}

    @property
    def message_count(self) -> int:
        """Messages written (so far, or in total once closed)."""
        return sum(self.counts.values())

    def _metadata_text(self) -> str:
        mcap = self._require_open()
        return metadata_yaml(topics=list(mcap.topics.values()), file_name=self.mcap_path.name,
                             start_ns=mcap.start_ns, end_ns=mcap.end_ns, message_count=mcap.message_count,
                             custom_data=self.custom_data, ros_distro=self.ros_distro)

    def _write_metadata(self) -> None:
        text = self._metadata_text()
        tmp = self.metadata_path.with_suffix('.yaml.tmp')
        tmp.write_text(text)
        os.replace(tmp, self.metadata_path)

    def close(self) -> None:
        """Finish the MCAP file (summary, indexes, rosbag2 record) and rewrite metadata.yaml."""
        if self._file is None:
            return
        self._final_counts = self.counts
        text = self._metadata_text()
        info = yaml.safe_load(text)['rosbag2_bagfile_information']
        serialized = dump_yaml(info)
        try:
            self._file.close(serialized, self.ros_distro)
        finally:
            self._write_metadata()
            self._file = None
            self._closed = True

    def __enter__(self) -> 'BagWriter':
        return self.open()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()
