"""``antenna-es bench analysis``: how fast a recorded run is decoded for the metrics.

The bag has the paper run's fast topics (``/clock``, ``/joint_states``,
``/received_power``, ``/effort_controller/commands``; one message of each per
500 Hz control sample, interleaved as ``antenna-es run`` records them) with
values from :func:`antenna_es.core.loop.simulate` of the ``paper`` scenario:
1 000 000 messages (``quick``: 100 000).  It is written once and kept in
``$TMPDIR/antenna_es_bench/`` (writing it is never timed; a damaged or
incomplete cached bag is rebuilt).

Timed, in the same run, on the same bag:

- ours: :func:`antenna_es.analysis.bag_adapter.load_run`'s decode
  (:meth:`BagReader.read_many` of the four topics into the arrays the metrics
  need; ``RunData.decode_s``, opening the bag and the scenario not counted);
  best and median of several repeats;
- ``rosbags``: ``rosbags.rosbag2.Reader.messages()`` + ``Typestore.deserialize_cdr``
  of each message, on the first :data:`ROSBAGS_MESSAGES` messages (a fixed
  subset: a pass over the whole bag is slow), messages/s;
- ``mcap_ros2``: ``mcap.reader`` + ``mcap_ros2.decoder.DecoderFactory`` on the
  first :data:`MCAP_ROS2_MESSAGES` messages, messages/s.

>>> from antenna_es.bench import load_plugins
>>> rows = load_plugins()['analysis'](True)       # doctest: +SKIP
"""
from __future__ import annotations

import os
import shutil
import statistics
import tempfile
import time
from collections.abc import Callable, Iterable, Iterator
from contextlib import AbstractContextManager, contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from antenna_es.bench import Row, benchmark, row

__all__ = ['BAG_TOPICS', 'FULL_MESSAGES', 'MCAP_ROS2_MESSAGES', 'QUICK_MESSAGES', 'ROSBAGS_MESSAGES',
           'bench_analysis', 'cached_bag', 'make_analysis_bag', 'time_decode', 'time_mcap_ros2', 'time_rosbags']

#: Topics of the benchmark bag, in the order they are written for each control sample.
BAG_TOPICS = {'/clock': 'rosgraph_msgs/msg/Clock',
              '/joint_states': 'sensor_msgs/msg/JointState',
              '/received_power': 'std_msgs/msg/Float64',
              '/effort_controller/commands': 'std_msgs/msg/Float64MultiArray'}
#: Receive-time offsets of the topics after the sample's time, ns (power after the state,
#: the controller's answer 0.1 ms later).
_LOG_OFFSET_NS = {'/clock': 0, '/joint_states': 5_000, '/received_power': 10_000,
                  '/effort_controller/commands': 100_000}
RATE_HZ = 500.0
T0_NS = 1_700_000_000_000_000_000
#: Bag sizes, messages (full run, ``quick``).
FULL_MESSAGES, QUICK_MESSAGES = 1_000_000, 100_000
#: Where the benchmark bags are kept (None: ``$TMPDIR/antenna_es_bench``).
CACHE_DIR: Path | None = None
#: Messages decoded by the rosbags and mcap_ros2 baselines (the first ones of the bag).
ROSBAGS_MESSAGES = 100_000
MCAP_ROS2_MESSAGES = 20_000
#: One simulated trajectory is at most this many samples (the paper's 100 s at 500 Hz);
#: longer bags are consecutive trajectories from different initial postures.
_RUN_SAMPLES = 50_000
_CACHE_VERSION = 1


def _samples(n_samples: int) -> dict[str, np.ndarray]:
    """``n_samples`` closed-loop samples of the paper scenario: t, θ, θ̇, τ, p."""
    from antenna_es.core.loop import simulate
    from antenna_es.core.scenario import load_scenario
    scn = load_scenario('paper')
    run_len = min(n_samples, _RUN_SAMPLES)
    n_runs = -(-n_samples // run_len)
    rng = np.random.default_rng(0)
    postures = [scn.posture('red'), scn.posture('blue')]
    theta0 = np.array([postures[i] if i < 2 else rng.uniform(-1.0, 1.0, 2) for i in range(n_runs)], dtype=float)
    res = simulate(scn, theta0, duration=run_len / scn.rate_hz)

    def stitch(a: np.ndarray) -> np.ndarray:                 # (T, B, ...) -> (B*T, ...)
        return np.swapaxes(a[:run_len], 0, 1).reshape(n_runs * run_len, *a.shape[2:])[:n_samples]
    return {'t': np.arange(n_samples) / RATE_HZ, 'theta': stitch(res.theta), 'theta_dot': stitch(res.theta_dot),
            'tau': stitch(res.tau), 'power': stitch(res.power)}


def _payloads(s: dict[str, np.ndarray]) -> dict[str, tuple[bytes, int]]:
    """CDR payloads of every sample per topic, as one blob of fixed-size records (bytes, size).

    Layouts are rclpy's (little-endian XCDR1, padding zeroed), built with numpy at once.
    """
    n = len(s['t'])
    stamp_ns = np.round(s['t'] * 1e9).astype(np.int64)
    sec, nsec = (stamp_ns // 1_000_000_000).astype('<i4'), (stamp_ns % 1_000_000_000).astype('<u4')
    head = np.frombuffer(b'\x00\x01\x00\x00', np.uint8)

    def records(size: int, fields: list[tuple[int, np.ndarray]], const: list[tuple[int, bytes]]) -> tuple[bytes, int]:
        mat = np.zeros((n, size), np.uint8)
        mat[:, :4] = head
        for off, raw in const:
            mat[:, off:off + len(raw)] = np.frombuffer(raw, np.uint8)
        for off, values in fields:
            b = np.ascontiguousarray(values).view(np.uint8).reshape(n, -1)
            mat[:, off:off + b.shape[1]] = b
        return mat.tobytes(), size

    u32 = lambda v: np.uint32(v).tobytes()           # noqa: E731
    names = u32(2) + u32(5) + b'tilt\x00\x00\x00\x00' + u32(8) + b'azimuth\x00'
    zeros2 = np.zeros((n, 2))
    return {
        '/clock': records(12, [(4, sec), (8, nsec)], []),
        # header(4) stamp(8) frame_id ''(8) names(28) | position, velocity, effort: count, (pad), 2 x f8
        '/joint_states': records(116, [(4, sec), (8, nsec), (52, s['theta'].astype('<f8')),
                                       (76, s['theta_dot'].astype('<f8')), (100, zeros2)],
                                 [(12, u32(1)), (20, names), (48, u32(2)), (68, u32(2)), (92, u32(2))]),
        '/received_power': records(12, [(4, s['power'].astype('<f8'))], []),
        # header(4) dim count 0, data_offset 0, data count 2, pad | 2 x f8
        '/effort_controller/commands': records(36, [(20, s['tau'].astype('<f8'))], [(12, u32(2))]),
    }


def make_analysis_bag(path: Path, n_messages: int) -> float:
    """Write the benchmark bag (``n_messages`` rounded down to a multiple of 4) at ``path``; return s."""
    from antenna_es.bag.writer import BagWriter
    start = time.perf_counter()
    n_samples = n_messages // len(BAG_TOPICS)
    blobs = _payloads(_samples(n_samples))
    log0 = T0_NS + np.round(np.arange(n_samples) * (1e9 / RATE_HZ)).astype(np.int64)
    with BagWriter(path, custom_data={'scenario': 'paper'}) as bag:
        writers = []
        for topic, msgtype in BAG_TOPICS.items():
            bag.add_topic(topic, msgtype)
            blob, size = blobs[topic]
            writers.append((bag.message_writer(topic), blob, size, _LOG_OFFSET_NS[topic]))
        for k, log in enumerate(log0.tolist()):
            for write, blob, size, offset in writers:
                write(blob[k * size:(k + 1) * size], log + offset, log)
    return time.perf_counter() - start


def cached_bag(n_messages: int, cache_dir: Path | None = None) -> tuple[Path, float | None]:
    """The benchmark bag of ``n_messages``, built if missing: (path, write seconds or None if cached)."""
    from antenna_es.bag.errors import BagError
    from antenna_es.bag.reader import BagReader
    root = Path(cache_dir) if cache_dir is not None else Path(tempfile.gettempdir()) / 'antenna_es_bench'
    path = root / f'analysis_{n_messages}_v{_CACHE_VERSION}'
    expected = n_messages // len(BAG_TOPICS) * len(BAG_TOPICS)
    if path.exists():
        try:
            with BagReader(path) as bag:
                if bag.message_count == expected and set(bag.topics) == set(BAG_TOPICS):
                    return path, None
        except BagError:
            pass
        shutil.rmtree(path, ignore_errors=True)
    root.mkdir(parents=True, exist_ok=True)
    tmp = root / f'.{path.name}.{os.getpid()}'        # built aside, renamed: never a half bag at `path`
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        write_s = make_analysis_bag(tmp / path.name, n_messages)
        try:
            os.replace(tmp / path.name, path)
        except OSError:
            if not path.is_dir():                      # else another run finished the same bag first
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return path, write_s


def time_decode(path: Path, repeats: int) -> dict[str, Any]:
    """``load_run(path)``'s decode time (``decode_s``) over ``repeats`` runs: messages, best/median s."""
    from antenna_es.analysis.bag_adapter import load_run
    times, count = [], 0
    for _ in range(repeats):
        run = load_run(path)
        count = sum(len(s['t']) for s in run.series.values())
        times.append(run.decode_s)
    return {'messages': count, 'best_s': min(times), 'median_s': statistics.median(times), 'times_s': times}


def _best_rate(messages: Callable[[], AbstractContextManager[Iterable[Any]]], limit: int, repeats: int) -> float:
    """Best messages/s over ``repeats`` passes of iterating ``messages()`` (decoding as it goes), up to ``limit``."""
    best = 0.0
    for _ in range(repeats):
        with messages() as decoded:
            n = 0
            start = time.perf_counter()
            for _ in decoded:
                n += 1
                if n >= limit:
                    break
            best = max(best, n / (time.perf_counter() - start))
    return best


def time_rosbags(path: Path, limit: int, repeats: int = 2) -> float:
    """Best messages/s of rosbags reading + deserialising the first ``limit`` messages."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)

    @contextmanager
    def messages() -> Iterator[Iterable[Any]]:
        with Reader(path) as reader:
            yield (store.deserialize_cdr(raw, conn.msgtype) for conn, _t, raw in reader.messages())
    return _best_rate(messages, limit, repeats)


def time_mcap_ros2(path: Path, limit: int, repeats: int = 2) -> float:
    """Best messages/s of ``mcap_ros2``'s decoder on the first ``limit`` messages."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    @contextmanager
    def messages() -> Iterator[Iterable[Any]]:
        with open(next(path.glob('*.mcap')), 'rb') as fh:
            yield make_reader(fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages()
    return _best_rate(messages, limit, repeats)


@benchmark('analysis')
def bench_analysis(quick: bool) -> list[Row]:
    """Messages/s decoded for the metrics on a paper-mix bag, against rosbags and mcap_ros2."""
    path, write_s = cached_bag(QUICK_MESSAGES if quick else FULL_MESSAGES, CACHE_DIR)
    time_decode(path, 1)                               # warm up: imports, page cache
    dec = time_decode(path, 5 if quick else 7)
    best = dec['messages'] / dec['best_s']
    median = dec['messages'] / dec['median_s']
    rosbags_rate = time_rosbags(path, min(ROSBAGS_MESSAGES, dec['messages']))
    mcap_rate = time_mcap_ros2(path, min(MCAP_ROS2_MESSAGES, dec['messages']))
    what = f'{dec["messages"]} msgs, JointState/Float64/Float64MultiArray/Clock'
    extra = {'median': median, 'repeats': len(dec['times_s']), 'decode_s': dec['times_s'],
             'bag': str(path), 'bag_write_s': write_s}
    rows = [row('analysis decode', f'messages/s decoded for metrics ({what})', best, 'msgs/s', rosbags_rate,
                f'rosbags Reader+deserialize_cdr, first {ROSBAGS_MESSAGES} msgs', '>= 1e6, >= 3x rosbags',
                best >= 1e6 and best >= 3 * rosbags_rate),
            row('analysis decode', f'messages/s decoded for metrics vs mcap_ros2 ({what})', best, 'msgs/s',
                mcap_rate, f'mcap_ros2 DecoderFactory, first {MCAP_ROS2_MESSAGES} msgs', 'info', None)]
    for r in rows:
        r.update(extra)
    return rows
