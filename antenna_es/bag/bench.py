"""Benchmarks of the bag layer (not part of the test run; ``antenna-es bench`` calls these).

>>> bench_reader(1_000_000)          # doctest: +SKIP
{'messages': 1000000, 'write_s': ..., 'read_series_msgs_per_s': ..., ...}
"""
from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from antenna_es.bag.reader import BagReader
from antenna_es.bag.writer import BagWriter

__all__ = ['bench_reader', 'bench_recorder', 'make_bench_bag']


def _joint_state_cdr(position: tuple[float, float], velocity: tuple[float, float],
                     effort: tuple[float, float], stamp_ns: int) -> bytes:
    """CDR of a JointState with joints (tilt, azimuth), byte-identical to rclpy's layout."""
    import struct
    body = struct.pack('<iI', stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000)
    body += struct.pack('<I', 1) + b'\x00' + b'\x00' * 3          # frame_id '' + pad
    body += struct.pack('<I', 2) + struct.pack('<I', 5) + b'tilt\x00' + b'\x00' * 3
    body += struct.pack('<I', 8) + b'azimuth\x00'
    for values in (position, velocity, effort):
        body += struct.pack('<I', 2)
        if len(body) % 8:
            body += b'\x00' * (8 - len(body) % 8)
        body += struct.pack('<2d', *values)
    return b'\x00\x01\x00\x00' + body


def make_bench_bag(path: Path, n_messages: int, msgtype: str = 'sensor_msgs/msg/JointState') -> float:
    """Write a bag of ``n_messages`` on one topic; return the write time, s."""
    import struct
    t0 = 1_700_000_000_000_000_000
    rng = np.random.default_rng(0)
    values = rng.standard_normal((n_messages, 6))
    start = time.perf_counter()
    with BagWriter(path) as bag:
        topic = '/joint_states' if msgtype.endswith('JointState') else '/received_power'
        bag.add_topic(topic, msgtype)
        for i in range(n_messages):
            stamp = t0 + i * 1_000_000
            if msgtype.endswith('JointState'):
                v = values[i]
                data = _joint_state_cdr((v[0], v[1]), (v[2], v[3]), (v[4], v[5]), stamp)
            else:
                data = b'\x00\x01\x00\x00' + struct.pack('<d', values[i, 0])
            bag.write(topic, data, stamp + 1000, stamp)
    return time.perf_counter() - start


def bench_reader(n_messages: int = 1_000_000, msgtype: str = 'sensor_msgs/msg/JointState',
                 compare: bool = False) -> dict[str, Any]:
    """Write an ``n_messages`` bag in a temp dir, time ``read_series`` on it (and, with
    ``compare``, the ``mcap_ros2`` and ``rosbags`` decoders on the first 100k messages).

    Returns messages/s figures and the write time (s).
    """
    out: dict[str, Any] = {'messages': n_messages, 'msgtype': msgtype}
    with tempfile.TemporaryDirectory(prefix='antenna_es_bench_') as tmp:
        path = Path(tmp) / 'bench'
        out['write_s'] = make_bench_bag(path, n_messages, msgtype)
        out['bag_bytes'] = sum(f.stat().st_size for f in path.iterdir())
        with BagReader(path) as bag:
            topic = next(iter(bag.topics))
            start = time.perf_counter()
            series = bag.read_series(topic)
            elapsed = time.perf_counter() - start
            assert len(series['t']) == n_messages
            out['read_series_s'] = elapsed
            out['read_series_msgs_per_s'] = n_messages / elapsed
            start = time.perf_counter()
            count = sum(1 for _ in bag.messages())
            out['raw_msgs_per_s'] = count / (time.perf_counter() - start)
        if compare:
            out.update(_compare(path, min(n_messages, 100_000)))
    return out


def _compare(path: Path, limit: int) -> dict[str, float]:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore
    res: dict[str, float] = {}
    with open(next(path.glob('*.mcap')), 'rb') as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        start = time.perf_counter()
        for i, _ in enumerate(reader.iter_decoded_messages()):
            if i + 1 >= limit:
                break
        res['mcap_ros2_msgs_per_s'] = limit / (time.perf_counter() - start)
    store = get_typestore(Stores.ROS2_JAZZY)
    with Reader(path) as reader:
        start = time.perf_counter()
        for i, (conn, _t, raw) in enumerate(reader.messages()):
            store.deserialize_cdr(raw, conn.msgtype)
            if i + 1 >= limit:
                break
        res['rosbags_msgs_per_s'] = limit / (time.perf_counter() - start)
    return res


def bench_recorder(n_messages: int = 20_000, rate_hz: float = 0.0, timeout: float = 60.0) -> dict[str, Any]:
    """Start a ``bag_recorder`` process, publish ``n_messages`` Float64 (reliable) as fast as
    possible (``rate_hz`` 0) or at ``rate_hz``, stop it with SIGINT; report received
    messages, loss and throughput (messages/s).
    """
    import signal

    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64

    from antenna_es.launch import Graph, wait_for

    out: dict[str, Any] = {'published': n_messages}
    with tempfile.TemporaryDirectory(prefix='antenna_es_bench_') as tmp, Graph(log_dir=Path(tmp) / 'logs') as graph:
        bag_dir = Path(tmp) / 'rec'
        rec = graph.add('bag_recorder', ['-p', f'output:={bag_dir}', '-p', 'topics:=[/bench]'])
        graph.start()
        ctx = rclpy.Context()
        rclpy.init(context=ctx, domain_id=graph.domain_id)
        try:
            node = rclpy.create_node('bench_pub', context=ctx)
            pub = node.create_publisher(Float64, '/bench', QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
            wait_for(lambda: pub.get_subscription_count() > 0, 20.0, 'recorder subscription', processes=[rec])
            start = time.perf_counter()
            period = 1.0 / rate_hz if rate_hz > 0 else 0.0
            for i in range(n_messages):
                pub.publish(Float64(data=float(i)))
                if period:
                    time.sleep(max(0.0, start + (i + 1) * period - time.perf_counter()))
            from rclpy.duration import Duration
            pub.wait_for_all_acked(Duration(seconds=timeout))
            out['publish_s'] = time.perf_counter() - start
            node.destroy_node()
        finally:
            rclpy.try_shutdown(context=ctx)
        out['exit_code'] = rec.stop(signal.SIGINT, timeout=20.0)
        with BagReader(bag_dir) as bag:
            received = bag.topics['/bench'].message_count if '/bench' in bag.topics else 0
        out['recorded'] = received
        out['lost'] = n_messages - received
        out['msgs_per_s'] = received / out['publish_s']
    return out
