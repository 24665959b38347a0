"""BagReader: fast decode paths against rclpy's own deserialisation, and bad input."""
from __future__ import annotations

import struct

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from antenna_es.bag import BagError, BagWriter, TruncatedBagError
from antenna_es.bag.reader import BagReader

serialize = pytest.importorskip('rclpy.serialization').serialize_message


def _write(path, topic, msgtype, msgs, **kw):
    with BagWriter(path, **kw) as bag:
        bag.add_topic(topic, msgtype)
        for i, m in enumerate(msgs):
            bag.write(topic, serialize(m), 1_000 + i, 500 + i)


@pytest.mark.parametrize('sizes', [[2] * 40, [0, 1, 3, 2, 0, 5] * 5, [0] * 7])
def test_joint_state_any_array_lengths(tmp_path, sizes):
    """Uniform layouts take the one-gather path, mixed ones the cursor path: same answers."""
    from sensor_msgs.msg import JointState
    rng = np.random.default_rng(len(sizes) + sum(sizes))
    msgs = []
    for i, k in enumerate(sizes):
        m = JointState(name=[f'j{j}' * (i % 3 + 1) for j in range(k)], position=rng.standard_normal(k).tolist(),
                       velocity=rng.standard_normal(k).tolist(),
                       effort=[] if i % 2 else rng.standard_normal(k).tolist())
        m.header.frame_id = 'f' * (i % 4)
        m.header.stamp.sec, m.header.stamp.nanosec = i, 7 * i
        msgs.append(m)
    _write(tmp_path / 'b', '/js', 'sensor_msgs/msg/JointState', msgs, chunk_size=1024)
    with BagReader(tmp_path / 'b') as bag:
        js = bag.read_series('/js')
    kmax = max(sizes)
    assert js['position'].shape == (len(msgs), kmax)
    for i, m in enumerate(msgs):
        assert_array_equal(js['position'][i, :len(m.position)], m.position)
        assert np.isnan(js['position'][i, len(m.position):]).all()
        assert_array_equal(js['effort'][i, :len(m.effort)], m.effort)
        assert js['stamp_ns'][i] == i * 10**9 + 7 * i
    assert list(js['name']) == list(msgs[0].name)


def test_float64_multi_array_varying_sizes_and_dims(tmp_path):
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension
    msgs = []
    for i in range(20):
        m = Float64MultiArray(data=[float(i)] * (i % 3 + 1))
        m.layout.dim = [MultiArrayDimension(label='x' * j, size=j, stride=j) for j in range(i % 4)]
        m.layout.data_offset = i
        msgs.append(m)
    _write(tmp_path / 'b', '/cmd', 'std_msgs/msg/Float64MultiArray', msgs)
    with BagReader(tmp_path / 'b') as bag:
        data = bag.read_series('/cmd')['data']
    assert data.shape == (20, 3)
    for i, m in enumerate(msgs):
        assert_array_equal(data[i, :len(m.data)], m.data)


@pytest.mark.parametrize('frames', [['base'] * 30, ['', 'b', 'base_link'] * 10])
def test_point_stamped_stamp_and_point(tmp_path, frames):
    """A stamped receiver's power (point.x) and its stamps, on both the uniform and the cursor path."""
    from geometry_msgs.msg import PointStamped
    rng = np.random.default_rng(len(set(frames)))
    msgs = []
    for i, frame in enumerate(frames):
        m = PointStamped()
        m.header.frame_id = frame
        m.header.stamp.sec, m.header.stamp.nanosec = 100 + i, 1_000 * i
        m.point.x, m.point.y, m.point.z = (float(v) for v in rng.standard_normal(3))
        msgs.append(m)
    _write(tmp_path / 'b', '/p', 'geometry_msgs/msg/PointStamped', msgs)
    with BagReader(tmp_path / 'b') as bag:
        ps = bag.read_series('/p')
    assert_array_equal(ps['point'], [[m.point.x, m.point.y, m.point.z] for m in msgs])
    assert_array_equal(ps['stamp_ns'], [(100 + i) * 10**9 + 1_000 * i for i in range(len(msgs))])


def test_reads_a_bag_written_by_rosbags(tmp_path):
    """An independent writer (rosbags, rosbag2 v9 + mcap) -> our reader."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    Float64 = store.types['std_msgs/msg/Float64']
    with Writer(tmp_path / 'rb', version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection('/p', 'std_msgs/msg/Float64', typestore=store)
        for i in range(100):
            writer.write(conn, 10 + i, store.serialize_cdr(Float64(data=i * 0.25), 'std_msgs/msg/Float64'))
    with BagReader(tmp_path / 'rb') as bag:
        series = bag.read_series('/p')
        assert bag.topics['/p'].message_count == 100
    assert_array_equal(series['data'], np.arange(100) * 0.25)
    assert_array_equal(series['log_time'], 10 + np.arange(100))


def test_bare_mcap_file_and_custom_data(tmp_path):
    from std_msgs.msg import Float64
    _write(tmp_path / 'b', '/p', 'std_msgs/msg/Float64', [Float64(data=1.0)], custom_data={'scenario': 'x'})
    with BagReader(tmp_path / 'b' / 'b_0.mcap') as bag:
        assert bag.custom_data == {'scenario': 'x'}
        assert bag.ros_distro == 'jazzy'
        assert bag.read_series('/p')['data'].tolist() == [1.0]


def test_unknown_topic_and_type_name_the_topic(tmp_path):
    from std_msgs.msg import String
    _write(tmp_path / 'b', '/s', 'std_msgs/msg/String', [String(data='hi')])
    with BagReader(tmp_path / 'b') as bag:
        with pytest.raises(BagError, match='/nope is not in'):
            bag.read_series('/nope')
        with pytest.raises(BagError, match='std_msgs/msg/String'):
            bag.read_series('/s')
        assert [m.data for m in bag.messages()] == [serialize(String(data='hi'))]


def test_bad_paths_name_the_path(tmp_path):
    with pytest.raises(BagError, match=f'{tmp_path / "missing"} does not exist'):
        BagReader(tmp_path / 'missing').open()
    with pytest.raises(BagError, match=f'{tmp_path} is not a rosbag2 bag'):
        BagReader(tmp_path).open()
    (tmp_path / 'empty.mcap').write_bytes(b'')
    with pytest.raises(BagError, match='empty.mcap is empty'):
        BagReader(tmp_path / 'empty.mcap').open()
    (tmp_path / 'text.mcap').write_text('hello, not mcap')
    with pytest.raises(BagError, match='text.mcap is not an MCAP file'):
        BagReader(tmp_path / 'text.mcap').open()


def test_truncated_bag_says_run_recover(tmp_path):
    path = tmp_path / 'b'
    with BagWriter(path, chunk_size=1024) as bag:
        bag.add_topic('/p', 'std_msgs/msg/Float64')
        for i in range(500):
            bag.write('/p', b'\x00\x01\x00\x00' + struct.pack('<d', i), i)
    mcap = path / 'b_0.mcap'
    data = mcap.read_bytes()
    mcap.write_bytes(data[:len(data) // 2])
    with pytest.raises(TruncatedBagError, match=f'antenna-es bag recover {path}'):
        BagReader(path).open()


def test_corrupt_chunk_says_run_recover(tmp_path):
    from mcap.reader import make_reader
    path = tmp_path / 'b'
    with BagWriter(path, chunk_size=1024) as bag:
        bag.add_topic('/p', 'std_msgs/msg/Float64')
        for i in range(500):
            bag.write('/p', b'\x00\x01\x00\x00' + struct.pack('<d', i), i)
    mcap = path / 'b_0.mcap'
    with open(mcap, 'rb') as fh:
        chunk = make_reader(fh).get_summary().chunk_indexes[1]
    data = bytearray(mcap.read_bytes())
    middle = chunk.chunk_start_offset + chunk.chunk_length // 2
    data[middle:middle + 16] = bytes(16)
    mcap.write_bytes(bytes(data))
    with BagReader(path) as bag:
        with pytest.raises(TruncatedBagError, match='antenna-es bag recover'):
            bag.read_series('/p')


def _mixed_messages():
    """(topic, msgtype, message) of a run-like mix, interleaved: variable-length arrays
    (NaN-padded on reading), varying header strings, and a type read_series does not decode."""
    from geometry_msgs.msg import Vector3Stamped
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, Float64MultiArray, String
    rng = np.random.default_rng(7)
    out = []
    for i in range(300):
        k = 2 if i < 150 else (0, 1, 3, 2)[i % 4]         # uniform chunks first, then mixed sizes
        js = JointState(name=['tilt', 'azimuth', 'x'][:k] if i % 7 else [f'j{j}' for j in range(k)],
                        position=rng.standard_normal(k).tolist(), velocity=rng.standard_normal(k).tolist(),
                        effort=[] if i % 5 == 0 else rng.standard_normal(k).tolist())
        js.header.frame_id = 'base' * (i % 3)
        js.header.stamp.sec, js.header.stamp.nanosec = divmod(i * 2_000_000, 1_000_000_000)
        clock = Clock()
        clock.clock = js.header.stamp
        out += [('/clock', 'rosgraph_msgs/msg/Clock', clock),
                ('/joint_states', 'sensor_msgs/msg/JointState', js),
                ('/received_power', 'std_msgs/msg/Float64', Float64(data=float(rng.standard_normal())))]
        cmd = Float64MultiArray(data=rng.standard_normal(2 if i < 200 else 1 + i % 3).tolist())
        out.append(('/effort_controller/commands', 'std_msgs/msg/Float64MultiArray', cmd))
        if i % 10 == 0:
            src = Vector3Stamped()
            src.header.stamp = js.header.stamp
            src.vector.x, src.vector.y, src.vector.z = rng.standard_normal(3).tolist()
            out.append(('/signal_source/direction', 'geometry_msgs/msg/Vector3Stamped', src))
        if i % 50 == 0:
            out.append(('/diagnostics_text', 'std_msgs/msg/String', String(data=f'ok {i}')))
    return out


SERIES_TOPICS = ['/joint_states', '/received_power', '/effort_controller/commands', '/signal_source/direction',
                 '/clock', '/silent']


def _assert_same(got, want):
    assert list(got) == list(want)
    for key in want:
        assert got[key].dtype == want[key].dtype, key
        assert_array_equal(got[key], want[key], err_msg=key)       # NaN padding compares equal


def _log_time(k, topic):
    """Log time of the k-th message; some /clock messages arrive late (out of log-time order)."""
    return 10_000 + 1000 * k - (8000 if topic == '/clock' and k % 9 == 0 else 0)


@pytest.fixture
def mixed_bag(tmp_path):
    path = tmp_path / 'mixed'
    with BagWriter(path, chunk_size=2048) as bag:                   # many chunks, each with several topics
        bag.add_topic('/silent', 'std_msgs/msg/Float64')             # recorded, never published
        for k, (topic, msgtype, msg) in enumerate(_mixed_messages()):
            bag.add_topic(topic, msgtype)
            bag.write(topic, serialize(msg), _log_time(k, topic), k)
    return path


def test_read_many_equals_read_series_per_topic(mixed_bag):
    sent = {}
    for k, (topic, _msgtype, msg) in enumerate(_mixed_messages()):
        sent.setdefault(topic, []).append((_log_time(k, topic), k, msg))
    with BagReader(mixed_bag) as bag:
        assert len(bag._sources[0].summary.chunk_indexes) > 10
        many = bag.read_many(SERIES_TOPICS + ['/clock'])            # duplicate read once
        assert list(many) == SERIES_TOPICS
        for topic in SERIES_TOPICS:
            _assert_same(many[topic], bag.read_series(topic))
        assert bag.read_many([]) == {}
    for topic in ('/clock', '/joint_states', '/effort_controller/commands'):     # against the messages sent
        expect = sorted(sent[topic], key=lambda m: m[0])
        assert_array_equal(many[topic]['log_time'], [m[0] for m in expect])
        assert_array_equal(many[topic]['publish_time'], [m[1] for m in expect])
    assert np.any(np.diff([m[0] for m in sent['/clock']]) < 0)
    for i, (_t, _k, m) in enumerate(sent['/joint_states']):
        assert_array_equal(many['/joint_states']['velocity'][i, :len(m.velocity)], m.velocity)
    for i, (_t, _k, m) in enumerate(sent['/effort_controller/commands']):
        assert_array_equal(many['/effort_controller/commands']['data'][i, :len(m.data)], m.data)
    js = many['/joint_states']
    assert js['position'].shape == (300, 3) and np.isnan(js['position'][150:]).any()
    assert np.isnan(many['/effort_controller/commands']['data'][200:]).any()
    assert len(many['/silent']['t']) == 0 and len(many['/signal_source/direction']['t']) == 30


def test_read_many_checks_every_topic_first(mixed_bag):
    with BagReader(mixed_bag) as bag:
        with pytest.raises(BagError, match='/nope is not in'):
            bag.read_many(['/clock', '/nope'])
        with pytest.raises(BagError, match='/diagnostics_text has type std_msgs/msg/String'):
            bag.read_many(['/clock', '/diagnostics_text'])


def test_read_many_without_message_indexes(tmp_path):
    """Chunks with no message index records (other writers) take the scan path: same answers."""
    from mcap.writer import IndexType, Writer

    from antenna_es.bag.schemas import full_msg_definition
    msgs = _mixed_messages()
    path = tmp_path / 'noindex.mcap'
    with open(path, 'wb') as fh:
        writer = Writer(fh, chunk_size=4096, index_types=IndexType.CHUNK)
        writer.start('ros2', 'test')
        channels = {}
        for k, (topic, msgtype, msg) in enumerate(msgs):
            if topic not in channels:
                schema = writer.register_schema(msgtype, 'ros2msg', full_msg_definition(msgtype).encode())
                channels[topic] = writer.register_channel(topic, 'cdr', schema)
            writer.add_message(channels[topic], 10_000 + k, serialize(msg), k)
        writer.finish()
    with BagReader(path) as bag:
        assert all(not c.message_index_offsets for c in bag._sources[0].summary.chunk_indexes)
        topics = SERIES_TOPICS[:-1]
        many = bag.read_many(topics)
        for topic in topics:
            _assert_same(many[topic], bag.read_series(topic))
            assert len(many[topic]['t']) == sum(t == topic for t, _, _ in msgs)


def test_read_many_corrupt_chunk_says_run_recover(mixed_bag):
    from mcap.reader import make_reader
    mcap = mixed_bag / 'mixed_0.mcap'
    with open(mcap, 'rb') as fh:
        chunk = make_reader(fh).get_summary().chunk_indexes[3]
    data = bytearray(mcap.read_bytes())
    middle = chunk.chunk_start_offset + chunk.chunk_length // 2
    data[middle:middle + 16] = bytes(16)
    mcap.write_bytes(bytes(data))
    with BagReader(mixed_bag) as bag:
        with pytest.raises(TruncatedBagError, match=f'chunk at byte {chunk.chunk_start_offset} .*antenna-es bag '
                           f'recover {mixed_bag}'):
            bag.read_many(SERIES_TOPICS)
