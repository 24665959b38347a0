"""Read rosbag2 bags (MCAP storage): topics, custom_data, raw messages, fast numpy series.

``BagReader(path)`` takes a bag directory (``metadata.yaml`` + ``*.mcap``) or a
bare ``.mcap`` file.  Raw messages come through the ``mcap`` library in
log-time order.  :meth:`BagReader.read_series` is the fast path for the types
the analysis needs, :meth:`BagReader.read_many` the same for several topics at
once: they locate the topics' messages through the MCAP chunk and message
indexes, decompress each chunk once (once for all the topics asked for) and
decode all its messages of each topic with vectorised numpy CDR parsing
(:mod:`antenna_es.bag.cdr`).
"""
from __future__ import annotations

import mmap
import os
import struct
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, Iterable, Iterator, NamedTuple

import numpy as np
import yaml

from antenna_es.bag.cdr import DECODERS, CdrFormatError, byte_windows, decode, joint_names
from antenna_es.bag.errors import BagError, TruncatedBagError

__all__ = ['BagReader', 'RawMessage', 'SERIES_TYPES', 'TopicInfo']

MCAP_MAGIC = b'\x89MCAP0\r\n'
#: Message types :meth:`BagReader.read_series` decodes.
SERIES_TYPES = tuple(DECODERS)
_OP_CHUNK, _OP_MESSAGE_INDEX, _OP_MESSAGE = 0x06, 0x07, 0x05
_INDEX_DTYPE = np.dtype([('log_time', '<u8'), ('offset', '<u8')])


class RawMessage(NamedTuple):
    """One recorded message: topic, receive and send time (ns since epoch), CDR bytes."""

    topic: str
    log_time: int
    publish_time: int
    data: bytes


@dataclass(frozen=True)
class TopicInfo:
    """A recorded topic.  ``offered_qos_profiles`` is the YAML text rosbag2 stores."""

    name: str
    msgtype: str
    message_count: int
    offered_qos_profiles: str
    type_description_hash: str


_ZSTD: Any = None


def _zstd() -> Any:
    global _ZSTD
    if _ZSTD is None:
        import zstandard
        _ZSTD = zstandard.ZstdDecompressor()
    return _ZSTD


def _recover_hint(mcap_path: Path) -> str:
    bag_dir = mcap_path.parent if (mcap_path.parent / 'metadata.yaml').exists() else mcap_path
    return f'run `antenna-es bag recover {bag_dir}`'


class _McapSource:
    """One MCAP file, opened and checked; its summary parsed by the mcap library."""

    def __init__(self, path: Path) -> None:
        from mcap.reader import SeekingReader

        self.path = path
        try:
            size = path.stat().st_size
        except FileNotFoundError:
            raise BagError(f'{path} does not exist') from None
        if not path.is_file():
            raise BagError(f'{path} is not a file')
        if size == 0:
            raise BagError(f'{path} is empty (0 bytes), not an MCAP file')
        self._fh = open(path, 'rb')
        try:
            head = self._fh.read(8)
            if head != MCAP_MAGIC:
                raise BagError(f'{path} is not an MCAP file (no MCAP magic at its start)')
            self._fh.seek(max(0, size - 8))
            if size < 8 + 9 + 20 + 8 or self._fh.read(8) != MCAP_MAGIC:
                raise TruncatedBagError(f'{path} is truncated or was never closed (no MCAP footer); '
                                        f'{_recover_hint(path)}')
            self._fh.seek(0)
            reader = SeekingReader(self._fh)
            try:
                self.header = reader.get_header()
                summary = reader.get_summary()
                self.rosbag2_metadata = {}
                for record in reader.iter_metadata() if summary and summary.metadata_indexes else ():
                    if record.name == 'rosbag2':
                        self.rosbag2_metadata = dict(record.metadata)
            except BagError:
                raise
            except Exception as exc:    # mcap raises a variety (struct.error, McapError, ValueError)
                raise TruncatedBagError(f'{path} is damaged ({type(exc).__name__}: {exc}); '
                                        f'{_recover_hint(path)}') from None
            if summary is None:
                raise TruncatedBagError(f'{path} has no summary section (not closed properly); '
                                        f'{_recover_hint(path)}')
            self.summary = summary
            self._reader = reader
            self.map = mmap.mmap(self._fh.fileno(), 0, access=mmap.ACCESS_READ)
        except BaseException:
            self._fh.close()
            raise

    def close(self) -> None:
        if getattr(self, 'map', None) is not None:
            self.map.close()
            self.map = None
        self._fh.close()

    def channel_counts(self) -> dict[int, int]:
        if self.summary.statistics is not None:
            return dict(self.summary.statistics.channel_message_counts)
        counts: dict[int, int] = {}
        for chunk in self.summary.chunk_indexes:
            for cid, offset in chunk.message_index_offsets.items():
                length = struct.unpack_from('<Q', self.map, offset + 11)[0]
                counts[cid] = counts.get(cid, 0) + length // 16
        return counts

    def _chunk_data(self, chunk: Any) -> np.ndarray:
        import zlib
        start = chunk.chunk_start_offset + 9 + 8 + 8 + 8
        crc = struct.unpack_from('<I', self.map, start)[0]
        comp_len = struct.unpack_from('<I', self.map, start + 4)[0]
        data_start = start + 4 + 4 + comp_len + 8
        raw = self.map[data_start:data_start + chunk.compressed_size]
        try:
            if chunk.compression == 'zstd':
                raw = _zstd().decompress(raw, max_output_size=chunk.uncompressed_size)
            elif chunk.compression == 'lz4':
                import lz4.frame
                raw = lz4.frame.decompress(raw)
            elif chunk.compression:
                raise BagError(f'{self.path}: chunk compression {chunk.compression!r} not supported')
        except BagError:
            raise
        except Exception as exc:
            raise TruncatedBagError(f'{self.path}: chunk at byte {chunk.chunk_start_offset} cannot be '
                                    f'decompressed ({exc}); {_recover_hint(self.path)}') from None
        if len(raw) != chunk.uncompressed_size or (crc and zlib.crc32(raw) != crc):
            raise TruncatedBagError(f'{self.path}: chunk at byte {chunk.chunk_start_offset} is corrupt '
                                    f'(size or CRC mismatch); {_recover_hint(self.path)}')
        return np.frombuffer(raw, dtype=np.uint8)

    def _message_index(self, offset: int, channel_id: int) -> np.ndarray:
        opcode, _length, cid, records_len = struct.unpack_from('<BQHI', self.map, offset)
        if opcode != _OP_MESSAGE_INDEX or cid != channel_id:
            raise TruncatedBagError(f'{self.path}: bad message index at byte {offset}; {_recover_hint(self.path)}')
        return np.frombuffer(self.map, dtype=_INDEX_DTYPE, count=records_len // 16, offset=offset + 15)

    @staticmethod
    def _scan(buf: np.ndarray, channel_ids: set[int]) -> tuple[np.ndarray, np.ndarray]:
        """(log time, offset) records and channel ids of ``channel_ids``' messages in a chunk
        without message indexes (slow path: one Python step per record)."""
        data = buf.tobytes()
        out, cids = [], []
        pos, n = 0, len(data)
        while pos + 9 <= n:
            opcode, length = struct.unpack_from('<BQ', data, pos)
            if opcode == _OP_MESSAGE:
                cid = struct.unpack_from('<H', data, pos + 9)[0]
                if cid in channel_ids:
                    out.append((struct.unpack_from('<Q', data, pos + 15)[0], pos))
                    cids.append(cid)
            pos += 9 + length
        index = np.array(out, dtype=_INDEX_DTYPE) if out else np.zeros(0, _INDEX_DTYPE)
        return index, np.array(cids, dtype=np.int64)

    def _decode(self, buf: np.ndarray, win: np.ndarray, index: np.ndarray, msgtype: str,
                topic: str) -> dict[str, np.ndarray]:
        """Decode the messages ``index`` points at in one decompressed chunk (all at once)."""
        rec = index['offset'].astype(np.int64)
        if np.any(rec + 31 > len(buf)) or np.any(buf[rec] != _OP_MESSAGE):
            raise TruncatedBagError(f'{self.path}: message index of {topic} does not match its chunk; '
                                    f'{_recover_hint(self.path)}')
        length = win[rec + 1].view('<u8').reshape(-1).astype(np.int64)
        log_time = index['log_time'].astype(np.int64)
        publish_time = win[rec + 23].view('<u8').reshape(-1).astype(np.int64)
        start, end = rec + 31, rec + 9 + length
        if np.any(end > len(buf)):
            raise TruncatedBagError(f'{self.path}: message of {topic} runs past its chunk; '
                                    f'{_recover_hint(self.path)}')
        try:
            fields = decode(msgtype, buf, start, end)
        except CdrFormatError as exc:
            raise BagError(f'{self.path}: a {msgtype} message on {topic} cannot be decoded: {exc}') from None
        fields['log_time'] = log_time
        fields['publish_time'] = publish_time
        if msgtype == 'sensor_msgs/msg/JointState' and '_first' not in fields:
            first = int(np.argmin(log_time))
            fields['_first'] = np.array([log_time[first]])
            fields['_names'] = np.array(joint_names(buf[start[first]:end[first]].tobytes()), dtype=str)
        return fields

    def series(self, wanted: dict[str, tuple[str, set[int]]]) -> dict[str, list[dict[str, np.ndarray]]]:
        """Per-chunk decoded parts of several topics: ``wanted`` maps topic -> (msgtype, its
        channel ids in this file).  Each chunk that holds any of them is decompressed once
        and all the wanted topics' messages in it are decoded from that one buffer."""
        owner = {cid: topic for topic, (_msgtype, ids) in wanted.items() for cid in ids}
        parts: dict[str, list[dict[str, np.ndarray]]] = {topic: [] for topic in wanted}
        for chunk in self.summary.chunk_indexes:
            present = {cid: o for cid, o in chunk.message_index_offsets.items() if cid in owner}
            if not present and chunk.message_index_offsets:
                continue
            buf = self._chunk_data(chunk)
            win = byte_windows(buf, 8)
            scanned = None if present else self._scan(buf, set(owner))
            for topic, (msgtype, ids) in wanted.items():
                if scanned is None:
                    found = [self._message_index(o, cid) for cid, o in present.items() if cid in ids]
                    if not found:
                        continue
                    index = found[0] if len(found) == 1 else np.concatenate(found)
                else:
                    index = scanned[0][np.isin(scanned[1], list(ids))]
                if len(index):
                    parts[topic].append(self._decode(buf, win, index, msgtype, topic))
        return parts

    def messages(self, topics: set[str] | None) -> Iterator[RawMessage]:
        try:
            for _schema, channel, message in self._reader.iter_messages(
                    topics=sorted(topics) if topics is not None else None, log_time_order=True):
                yield RawMessage(channel.topic, message.log_time, message.publish_time, bytes(message.data))
        except BagError:
            raise
        except Exception as exc:
            raise TruncatedBagError(f'{self.path} is damaged ({type(exc).__name__}: {exc}); '
                                    f'{_recover_hint(self.path)}') from None


def _stack(parts: list[np.ndarray]) -> np.ndarray:
    """Concatenate along axis 0, NaN-padding 2-D parts of different widths."""
    if parts[0].ndim == 2:
        width = max(p.shape[1] for p in parts)
        parts = [p if p.shape[1] == width else
                 np.pad(p, ((0, 0), (0, width - p.shape[1])), constant_values=np.nan) for p in parts]
    return np.concatenate(parts)


class BagReader:
    """Read a rosbag2 bag (directory or bare ``.mcap``); a context manager.

    >>> with BagReader('bags/run1') as bag:                    # doctest: +SKIP
    ...     bag.topics['/joint_states'].message_count
    ...     js = bag.read_series('/joint_states')              # js['t'], js['position'] (N, 2)

    Raises :class:`BagError` naming the path for a missing path, a directory
    that is not a bag or an empty/non-MCAP file, and :class:`TruncatedBagError`
    (saying to run ``antenna-es bag recover``) for a truncated or corrupt MCAP file.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self.metadata: dict[str, Any] = {}
        self._sources: list[_McapSource] = []
        self._topics: dict[str, TopicInfo] = {}
        self._channels: dict[str, list[tuple[_McapSource, int]]] = {}

    # -- opening ---------------------------------------------------------------------------
    def _mcap_paths(self) -> list[Path]:
        path = self.path
        if not path.exists():
            raise BagError(f'{path} does not exist')
        if path.is_file():
            return [path]
        if not path.is_dir():
            raise BagError(f'{path} is neither a bag directory nor an .mcap file')
        meta = path / 'metadata.yaml'
        if not meta.is_file():
            found = sorted(path.glob('*.mcap'))
            hint = (f'; it holds {", ".join(p.name for p in found)}: run `antenna-es bag recover {path}`'
                    if found else '')
            raise BagError(f'{path} is not a rosbag2 bag (no metadata.yaml){hint}')
        try:
            doc = yaml.safe_load(meta.read_text())
            info = doc['rosbag2_bagfile_information']
            files = [str(f) for f in info['relative_file_paths']]
        except (yaml.YAMLError, KeyError, TypeError) as exc:
            raise BagError(f'{meta} is not rosbag2 metadata ({type(exc).__name__}: {exc})') from None
        if info.get('storage_identifier') != 'mcap':
            raise BagError(f'{meta}: storage {info.get("storage_identifier")!r} not supported (only mcap)')
        if info.get('compression_mode'):
            raise BagError(f'{meta}: compression mode {info["compression_mode"]!r} not supported '
                           '(only per-chunk compression inside MCAP)')
        self.metadata = info
        paths = [path / Path(f).name for f in files]
        missing = [p for p in paths if not p.exists()]
        if missing:
            raise BagError(f'{path}: bag file(s) {", ".join(str(p) for p in missing)} listed in '
                           f'metadata.yaml are missing')
        if not paths:
            raise BagError(f'{meta} lists no bag files')
        return paths

    def open(self) -> 'BagReader':
        """Check every file and read the summaries (no message data is read here)."""
        try:
            for mcap_path in self._mcap_paths():
                self._sources.append(_McapSource(mcap_path))
            self._index()
        except BaseException:
            self.close()
            raise
        return self

    def _index(self) -> None:
        counts: dict[str, int] = {}
        first: dict[str, TopicInfo] = {}
        for src in self._sources:
            chan_counts = src.channel_counts()
            for cid, channel in src.summary.channels.items():
                schema = src.summary.schemas.get(channel.schema_id)
                msgtype = schema.name if schema is not None else ''
                if channel.topic in first and first[channel.topic].msgtype != msgtype:
                    raise BagError(f'{src.path}: topic {channel.topic} has types {first[channel.topic].msgtype} '
                                   f'and {msgtype}; not supported')
                first.setdefault(channel.topic, TopicInfo(
                    channel.topic, msgtype, 0, channel.metadata.get('offered_qos_profiles', ''),
                    channel.metadata.get('topic_type_hash', '')))
                counts[channel.topic] = counts.get(channel.topic, 0) + chan_counts.get(cid, 0)
                self._channels.setdefault(channel.topic, []).append((src, cid))
        self._topics = {name: TopicInfo(info.name, info.msgtype, counts[name], info.offered_qos_profiles,
                                        info.type_description_hash) for name, info in first.items()}
        if not self.metadata and self._sources and self._sources[0].rosbag2_metadata.get('serialized_metadata'):
            try:
                self.metadata = yaml.safe_load(self._sources[0].rosbag2_metadata['serialized_metadata']) or {}
            except yaml.YAMLError:
                self.metadata = {}

    def close(self) -> None:
        for src in self._sources:
            src.close()
        self._sources = []

    def __enter__(self) -> 'BagReader':
        return self.open()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    # -- what is in it ---------------------------------------------------------------------
    def _require_open(self) -> None:
        if not self._sources:
            raise BagError(f'bag {self.path} is not open')

    @property
    def files(self) -> list[Path]:
        """The MCAP files read."""
        return [s.path for s in self._sources]

    @property
    def topics(self) -> dict[str, TopicInfo]:
        """Recorded topics (name -> type, message count from the MCAP statistics, QoS, hash)."""
        self._require_open()
        return dict(self._topics)

    @property
    def custom_data(self) -> dict[str, str]:
        """metadata ``custom_data`` (str -> str; empty if none)."""
        data = self.metadata.get('custom_data') or {}
        return {str(k): str(v) for k, v in data.items()}

    @property
    def ros_distro(self) -> str:
        return str(self.metadata.get('ros_distro', '') or '')

    @property
    def message_count(self) -> int:
        return sum(t.message_count for t in self.topics.values())

    @property
    def start_time(self) -> int:
        """Earliest log time, ns since epoch (0 for an empty bag)."""
        stats = [s.summary.statistics for s in self._sources if s.summary.statistics and
                 s.summary.statistics.message_count]
        return min((st.message_start_time for st in stats), default=0)

    @property
    def end_time(self) -> int:
        """Latest log time, ns since epoch (0 for an empty bag)."""
        stats = [s.summary.statistics for s in self._sources if s.summary.statistics and
                 s.summary.statistics.message_count]
        return max((st.message_end_time for st in stats), default=0)

    @property
    def duration(self) -> int:
        """``end_time - start_time``, ns."""
        return self.end_time - self.start_time

    def _topic(self, topic: str) -> TopicInfo:
        self._require_open()
        if topic not in self._topics:
            known = ', '.join(sorted(self._topics)) or 'none'
            raise BagError(f'topic {topic} is not in {self.path} (recorded topics: {known})')
        return self._topics[topic]

    # -- messages --------------------------------------------------------------------------
    def messages(self, topics: Iterable[str] | None = None) -> Iterator[RawMessage]:
        """Raw messages of ``topics`` (default: all), in log-time order within each file."""
        self._require_open()
        wanted = None
        if topics is not None:
            wanted = set(topics)
            for topic in wanted:
                self._topic(topic)
        for src in self._sources:
            yield from src.messages(wanted)

    def read_series(self, topic: str) -> dict[str, np.ndarray]:
        """All messages of ``topic`` decoded into arrays, sorted by log time.

        Always: ``t`` (log time, s since epoch, float64), ``log_time`` and
        ``publish_time`` (int64 ns).  Per type (N messages, k elements):

        - ``std_msgs/msg/Float64``: ``data`` (N,)
        - ``std_msgs/msg/Float64MultiArray``: ``data`` (N, k)
        - ``sensor_msgs/msg/JointState``: ``stamp`` (s), ``stamp_ns``, ``position``,
          ``velocity``, ``effort`` (N, k each), ``name`` (k,) from the first message
        - ``geometry_msgs/msg/Vector3Stamped``: ``stamp``, ``stamp_ns``, ``vector`` (N, 3)
        - ``geometry_msgs/msg/PointStamped``: ``stamp``, ``stamp_ns``, ``point`` (N, 3)
        - ``rosgraph_msgs/msg/Clock``: ``clock`` (s), ``clock_ns``

        Arrays whose length varies between messages are NaN-padded to the longest.
        To read several topics, :meth:`read_many` is faster (one pass over the chunks).
        """
        return self.read_many([topic])[topic]

    def read_many(self, topics: Iterable[str]) -> dict[str, dict[str, np.ndarray]]:
        """Several topics decoded at once: topic -> the dict :meth:`read_series` gives.

        Each MCAP chunk holding any of ``topics`` is decompressed (and CRC-checked)
        once, and every wanted topic's messages in it are decoded from that buffer
        with vectorised numpy CDR parsing, so reading the four topics of a run costs
        about one pass over the file instead of four.  All topics are checked (known,
        of a type in :data:`SERIES_TYPES`) before anything is decoded; the result
        keeps the order of ``topics`` (duplicates once).
        """
        names = list(dict.fromkeys(topics))
        infos = {topic: self._topic(topic) for topic in names}
        for topic, info in infos.items():
            if info.msgtype not in DECODERS:
                raise BagError(f'topic {topic} has type {info.msgtype}; read_series/read_many decode '
                               f'{", ".join(SERIES_TYPES)} (use messages() for others)')
        parts: dict[str, list[dict[str, np.ndarray]]] = {topic: [] for topic in names}
        for src in self._sources:
            wanted = {topic: (infos[topic].msgtype, {cid for s, cid in self._channels[topic] if s is src})
                      for topic in names}
            wanted = {topic: spec for topic, spec in wanted.items() if spec[1]}
            if wanted:
                for topic, found in src.series(wanted).items():
                    parts[topic].extend(found)
        return {topic: self._merge(parts[topic], infos[topic].msgtype) for topic in names}

    @staticmethod
    def _merge(parts: list[dict[str, np.ndarray]], msgtype: str) -> dict[str, np.ndarray]:
        names: np.ndarray | None = None
        if parts and '_names' in parts[0]:
            best = min(parts, key=lambda p: int(p['_first'][0]))
            names = best['_names']
        if not parts:
            none = np.zeros(0, np.int64)
            out = {'log_time': none, 'publish_time': none, **decode(msgtype, np.zeros(0, np.uint8), none, none)}
        else:
            keys = [k for k in parts[0] if not k.startswith('_')]
            out = {k: _stack([p[k] for p in parts]) if len(parts) > 1 else parts[0][k] for k in keys}
            order = None
            log_time = out['log_time']
            if len(log_time) > 1 and np.any(log_time[1:] < log_time[:-1]):
                order = np.argsort(log_time, kind='stable')
            if order is not None:
                out = {k: v[order] for k, v in out.items()}
        out['t'] = out['log_time'] * 1e-9
        if msgtype == 'sensor_msgs/msg/JointState':
            out['name'] = names if names is not None else np.zeros(0, dtype=str)
        return out
