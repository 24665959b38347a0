"""Rebuild a valid bag from an MCAP file that was cut short (recorder killed, disk full).

The ``mcap`` library reads a truncated file front to back without its summary.
Everything up to the last complete (CRC-checked) chunk is copied into a new
MCAP file with summary, indexes and the ``rosbag2`` record, and
``metadata.yaml`` is rebuilt with the real counts.  The original file is never
destroyed: the new one is written beside it first, then the original is moved
aside to ``<name>.mcap.truncated``.  ``custom_data`` is kept from the old
``metadata.yaml`` (written when the recording started).
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from antenna_es.bag.errors import BagError, TruncatedBagError
from antenna_es.bag.writer import ROS_DISTRO, McapFile, TopicSpec, dump_yaml, metadata_yaml

__all__ = ['FileRecovery', 'RecoveryReport', 'ScanResult', 'recover', 'scan_mcap']

TRUNCATED_SUFFIX = '.truncated'


@dataclass
class ScanResult:
    """What a front-to-back read of an MCAP file finds (nothing is modified)."""

    path: Path
    counts: dict[str, int]
    chunks: int
    good_bytes: int              #: offset after the last complete record
    file_bytes: int
    complete: bool               #: the footer was reached
    error: str = ''              #: why reading stopped early


@dataclass
class FileRecovery:
    path: Path                   #: the (new) valid MCAP file
    original: Path | None        #: where the truncated original now is (None: it was valid)
    scan: ScanResult


@dataclass
class RecoveryReport:
    bag: Path
    files: list[FileRecovery] = field(default_factory=list)

    @property
    def counts(self) -> dict[str, int]:
        """Recovered messages per topic, over all files."""
        out: dict[str, int] = {}
        for f in self.files:
            for topic, n in f.scan.counts.items():
                out[topic] = out.get(topic, 0) + n
        return out

    def lines(self) -> list[str]:
        """Human-readable summary, one fact per line."""
        out = []
        for f in self.files:
            s = f.scan
            if f.original is None:
                out.append(f'{f.path}: valid already ({sum(s.counts.values())} messages), left as is')
                continue
            out.append(f'{f.path}: recovered {sum(s.counts.values())} messages in {s.chunks} complete '
                       f'chunk(s); {s.file_bytes - s.good_bytes} trailing byte(s) could not be used'
                       + (f' ({s.error})' if s.error else ''))
            out.append(f'original kept as {f.original}')
        for topic, n in sorted(self.counts.items()):
            out.append(f'  {topic}: {n}')
        out.append(f'rewrote {self.bag / "metadata.yaml"}')
        return out


def _records(path: Path, handler: Any) -> ScanResult:
    """Stream ``path``'s records into ``handler(record)``; stop at the first bad one."""
    from mcap.records import Chunk, Footer
    from mcap.stream_reader import StreamReader, breakup_chunk

    size = path.stat().st_size
    counts: dict[str, int] = {}
    topics: dict[int, str] = {}
    chunks = 0
    good = 0
    complete = False
    error = ''
    with open(path, 'rb') as fh:
        if fh.read(8) != b'\x89MCAP0\r\n':
            raise BagError(f'{path} is not an MCAP file (no MCAP magic at its start); nothing to recover')
        fh.seek(0)
        reader = StreamReader(fh, emit_chunks=True)
        try:
            for record in reader.records:
                inner = breakup_chunk(record, validate_crc=True) if isinstance(record, Chunk) else [record]
                for rec in inner:
                    kind = type(rec).__name__
                    if kind == 'Channel':
                        topics[rec.id] = rec.topic
                        counts.setdefault(rec.topic, 0)
                    elif kind == 'Message':
                        topic = topics.get(rec.channel_id)
                        if topic is None:
                            continue
                        counts[topic] += 1
                    handler(rec)
                chunks += isinstance(record, Chunk)
                good = fh.tell()
                if isinstance(record, Footer):
                    complete = True
        except Exception as exc:     # truncation shows as EndOfFile, struct.error, CRC or zstd errors
            error = f'{type(exc).__name__}: {exc}'.strip().rstrip(':')
    if complete:
        good = size
    return ScanResult(path, counts, chunks, good, size, complete, error)


def scan_mcap(path: str | os.PathLike[str]) -> ScanResult:
    """Count the messages per topic that :func:`recover` would keep from ``path``."""
    path = Path(path)
    if not path.is_file():
        raise BagError(f'{path} does not exist or is not a file')
    return _records(path, lambda rec: None)


def _qos_list(text: str) -> list[dict[str, Any]]:
    try:
        items = yaml.safe_load(text) if text else []
    except yaml.YAMLError:
        return []
    return [dict(i) for i in items] if isinstance(items, list) else []


def _rebuild(src: Path, dst: Path) -> tuple[ScanResult, list[TopicSpec], McapFile]:
    out = McapFile(dst)
    schemas: dict[int, Any] = {}
    specs: dict[int, TopicSpec] = {}

    def handle(rec: Any) -> None:
        kind = type(rec).__name__
        if kind == 'Schema':
            schemas[rec.id] = rec
        elif kind == 'Channel':
            schema = schemas.get(rec.schema_id)
            if schema is None or rec.id in specs:
                return
            specs[rec.id] = out.add_topic(
                rec.topic, schema.name,
                offered_qos_profiles=_qos_list(rec.metadata.get('offered_qos_profiles', '')),
                type_description_hash=rec.metadata.get('topic_type_hash', ''),
                msgdef=bytes(schema.data).decode(errors='replace'))
        elif kind == 'Message':
            spec = specs.get(rec.channel_id)
            if spec is not None:
                out.write(spec, bytes(rec.data), rec.log_time, rec.publish_time, rec.sequence)

    try:
        scan = _records(src, handle)
    except BaseException:
        out.close('')
        dst.unlink(missing_ok=True)
        raise
    return scan, list(specs.values()), out


def _bag_files(bag: Path) -> tuple[list[Path], dict[str, str]]:
    meta = bag / 'metadata.yaml'
    custom: dict[str, str] = {}
    files: list[Path] = []
    if meta.is_file():
        try:
            info = (yaml.safe_load(meta.read_text()) or {}).get('rosbag2_bagfile_information', {})
            custom = {str(k): str(v) for k, v in (info.get('custom_data') or {}).items()}
            files = [bag / Path(str(f)).name for f in info.get('relative_file_paths') or []]
        except (yaml.YAMLError, AttributeError, TypeError):
            files = []
    if not files:
        files = sorted(p for p in bag.glob('*.mcap'))
    if not files:
        raise BagError(f'{bag} holds no .mcap file; nothing to recover')
    missing = [f for f in files if not f.exists()]
    if missing:
        raise BagError(f'{bag}: {", ".join(str(m) for m in missing)} missing; nothing to recover from them')
    return files, custom


def recover(path: str | os.PathLike[str]) -> RecoveryReport:
    """Make the bag at ``path`` (a bag directory, or one ``.mcap`` file in it) readable again.

    Valid files are left alone; truncated ones are rebuilt (original moved to
    ``*.mcap.truncated``).  ``metadata.yaml`` is rewritten from what the files
    hold.  Raises :class:`BagError` naming the path if there is nothing to recover.
    """
    from antenna_es.bag.reader import _McapSource

    path = Path(path)
    if not path.exists():
        raise BagError(f'{path} does not exist')
    bag = path.parent if path.is_file() else path
    files, custom = _bag_files(bag) if path.is_dir() else ([path], _bag_files(bag)[1] if
                                                            (bag / 'metadata.yaml').exists() else {})
    report = RecoveryReport(bag)
    all_specs: list[TopicSpec] = []
    start_ns = end_ns = 0
    total = 0
    for mcap_path in files:
        if mcap_path.stat().st_size == 0:
            raise BagError(f'{mcap_path} is empty (0 bytes); nothing to recover')
        try:
            src = _McapSource(mcap_path)
        except TruncatedBagError:
            src = None
        if src is not None:                 # valid: only collect what metadata.yaml needs
            try:
                scan, specs, t0, t1, n = _describe(src)
            finally:
                src.close()
            report.files.append(FileRecovery(mcap_path, None, scan))
        else:
            aside = mcap_path.with_name(mcap_path.name + TRUNCATED_SUFFIX)
            if aside.exists():
                raise BagError(f'{aside} exists already (from an earlier recovery?); move it away first')
            tmp = mcap_path.with_name(mcap_path.name + '.recovering')
            tmp.unlink(missing_ok=True)
            scan, specs, out = _rebuild(mcap_path, tmp)
            t0, t1, n = out.start_ns, out.end_ns, out.message_count
            info = yaml.safe_load(metadata_yaml(topics=specs, file_name=mcap_path.name, start_ns=t0, end_ns=t1,
                                                message_count=n, custom_data=custom))
            out.close(dump_yaml(info['rosbag2_bagfile_information']), ROS_DISTRO)
            os.rename(mcap_path, aside)
            os.rename(tmp, mcap_path)
            report.files.append(FileRecovery(mcap_path, aside, scan))
        if n:
            start_ns = t0 if not total else min(start_ns, t0)
            end_ns = max(end_ns, t1)
            total += n
        _merge_specs(all_specs, specs)
    text = metadata_yaml(topics=all_specs, file_name=files[0].name, start_ns=start_ns, end_ns=end_ns,
                         message_count=total, custom_data=custom)
    if len(files) > 1:
        doc = yaml.safe_load(text)
        info = doc['rosbag2_bagfile_information']
        info['relative_file_paths'] = [f.name for f in files]
        info['files'] = [{'path': f.path.name, 'starting_time': {'nanoseconds_since_epoch': 0},
                          'duration': {'nanoseconds': 0}, 'message_count': sum(f.scan.counts.values())}
                         for f in report.files]
        text = dump_yaml(doc)
    tmp_meta = bag / 'metadata.yaml.tmp'
    tmp_meta.write_text(text)
    os.replace(tmp_meta, bag / 'metadata.yaml')
    return report


def _merge_specs(into: list[TopicSpec], new: list[TopicSpec]) -> None:
    known = {s.name: s for s in into}
    for spec in new:
        if spec.name in known:
            known[spec.name].message_count += spec.message_count
        else:
            copy = TopicSpec(spec.name, spec.msgtype, spec.type_hash, spec.offered_qos_profiles,
                             spec.channel_id, spec.message_count)
            into.append(copy)
            known[spec.name] = copy


def _describe(src: Any) -> tuple[ScanResult, list[TopicSpec], int, int, int]:
    summary = src.summary
    counts = src.channel_counts()
    specs = []
    by_topic: dict[str, int] = {}
    for cid, ch in summary.channels.items():
        schema = summary.schemas.get(ch.schema_id)
        specs.append(TopicSpec(ch.topic, schema.name if schema else '', ch.metadata.get('topic_type_hash', ''),
                               _qos_list(ch.metadata.get('offered_qos_profiles', '')), cid, counts.get(cid, 0)))
        by_topic[ch.topic] = by_topic.get(ch.topic, 0) + counts.get(cid, 0)
    stats = summary.statistics
    n = sum(by_topic.values())
    t0 = stats.message_start_time if stats and n else 0
    t1 = stats.message_end_time if stats and n else 0
    size = src.path.stat().st_size
    return ScanResult(src.path, by_topic, len(summary.chunk_indexes), size, size, True), specs, t0, t1, n
