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
                       velocity=rng.standard_normal(k).tolist(), effort=[] if i % 2 else rng.standard_normal(k).tolist())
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
