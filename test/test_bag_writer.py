"""BagWriter: rosbag2 (Jazzy, mcap) layout, round trips through three independent readers."""
from __future__ import annotations

import struct

import numpy as np
import pytest
import yaml
from numpy.testing import assert_allclose, assert_array_equal

from antenna_es.bag import BagError, BagWriter
from antenna_es.bag.reader import BagReader
from antenna_es.bag.recover import scan_mcap
from antenna_es.bag.schemas import full_msg_definition, type_hash

rclpy_serialization = pytest.importorskip('rclpy.serialization')
serialize = rclpy_serialization.serialize_message

T0 = 1_700_000_000_123_456_789


def _messages(n: int = 50):
    """(topic, type, message object, log_time, publish_time) for the five analysis types."""
    from builtin_interfaces.msg import Time
    from geometry_msgs.msg import Vector3Stamped
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension

    rng = np.random.default_rng(42)
    out = []
    for i in range(n):
        t = T0 + i * 1_000_000
        js = JointState(name=['tilt', 'azimuth'], position=rng.standard_normal(2).tolist(),
                        velocity=rng.standard_normal(2).tolist(), effort=rng.standard_normal(2).tolist())
        js.header.stamp = Time(sec=t // 10**9, nanosec=t % 10**9)
        js.header.frame_id = 'base'
        out.append(('/joint_states', 'sensor_msgs/msg/JointState', js, t + 500, t))
        out.append(('/received_power', 'std_msgs/msg/Float64', Float64(data=float(rng.standard_normal())),
                    t + 700, t + 100))
        cmd = Float64MultiArray(data=rng.standard_normal(2).tolist())
        cmd.layout.dim = [MultiArrayDimension(label='joint', size=2, stride=2)]
        out.append(('/effort_controller/commands', 'std_msgs/msg/Float64MultiArray', cmd, t + 800, t + 200))
        vec = Vector3Stamped()
        vec.header.stamp = Time(sec=t // 10**9, nanosec=t % 10**9)
        vec.vector.x, vec.vector.y, vec.vector.z = rng.standard_normal(3).tolist()
        out.append(('/signal_source/direction', 'geometry_msgs/msg/Vector3Stamped', vec, t + 900, t + 300))
        out.append(('/clock', 'rosgraph_msgs/msg/Clock', Clock(clock=Time(sec=i, nanosec=5 * i)), t + 950, t + 400))
    return out


def _write(path, messages, **kwargs):
    qos = [{'history': 'keep_last', 'depth': 10, 'reliability': 'reliable', 'durability': 'transient_local',
            'deadline': 2**63 - 1}]
    with BagWriter(path, **kwargs) as bag:
        for topic, msgtype, _m, _lt, _pt in messages:
            bag.add_topic(topic, msgtype, offered_qos_profiles=qos)
        for topic, _t, msg, log_time, pub_time in messages:
            bag.write(topic, serialize(msg), log_time, pub_time)
    return bag


@pytest.fixture(scope='module')
def written(tmp_path_factory):
    path = tmp_path_factory.mktemp('bags') / 'run1'
    msgs = _messages()
    _write(path, msgs, custom_data={'scenario': 'paper', 'parameters': '{"k1": 0.3}'})
    return path, msgs


def _by_topic(msgs):
    out: dict[str, list] = {}
    for m in msgs:
        out.setdefault(m[0], []).append(m)
    return out


def test_metadata_yaml_is_rosbag2_v9(written):
    path, msgs = written
    info = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['version'] == 9
    assert info['storage_identifier'] == 'mcap'
    assert info['ros_distro'] == 'jazzy'
    assert info['compression_format'] == '' and info['compression_mode'] == ''
    assert info['relative_file_paths'] == ['run1_0.mcap']
    assert info['message_count'] == len(msgs)
    log_times = [m[3] for m in msgs]
    assert info['starting_time']['nanoseconds_since_epoch'] == min(log_times)
    assert info['duration']['nanoseconds'] == max(log_times) - min(log_times)
    assert info['files'] == [{'path': 'run1_0.mcap', 'starting_time': info['starting_time'],
                              'duration': info['duration'], 'message_count': len(msgs)}]
    assert info['custom_data'] == {'scenario': 'paper', 'parameters': '{"k1": 0.3}'}
    topics = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
    counts = {k: len(v) for k, v in _by_topic(msgs).items()}
    assert {k: t['message_count'] for k, t in topics.items()} == counts
    js = topics['/joint_states']['topic_metadata']
    assert js['type'] == 'sensor_msgs/msg/JointState' and js['serialization_format'] == 'cdr'
    assert js['type_description_hash'] == type_hash('sensor_msgs/msg/JointState')
    qos = js['offered_qos_profiles'][0]
    assert qos['reliability'] == 'reliable' and qos['durability'] == 'transient_local'
    assert qos['deadline'] == {'sec': 9223372036, 'nsec': 854775807}


def test_type_hash_is_the_installed_rihs01():
    import json
    import sys
    from pathlib import Path
    doc = json.loads((Path(sys.prefix) / 'share/std_msgs/msg/Float64.json').read_text())
    assert type_hash('std_msgs/msg/Float64') == doc['type_hashes'][0]['hash_string']
    assert type_hash('std_msgs/msg/Float64').startswith('RIHS01_') and len(type_hash('std_msgs/msg/Float64')) == 71


def test_schema_text_is_ros2_bag_record_format():
    import sys
    from pathlib import Path
    share = Path(sys.prefix) / 'share'
    text = full_msg_definition('sensor_msgs/msg/JointState')
    sep = '\n' + '=' * 80 + '\n'
    parts = text.split(sep)
    assert parts[0] == (share / 'sensor_msgs/msg/JointState.msg').read_text()
    assert parts[1] == 'MSG: std_msgs/Header\n' + (share / 'std_msgs/msg/Header.msg').read_text()
    assert parts[2] == 'MSG: builtin_interfaces/Time\n' + (share / 'builtin_interfaces/msg/Time.msg').read_text()
    assert len(parts) == 3
    # each dependency once, depth first, direct dependencies sorted
    multi = full_msg_definition('std_msgs/msg/Float64MultiArray')
    assert [line for line in multi.splitlines() if line.startswith('MSG: ')] == [
        'MSG: std_msgs/MultiArrayLayout', 'MSG: std_msgs/MultiArrayDimension']


def test_mcap_records_match_rosbag2(written):
    from mcap.reader import make_reader
    path, msgs = written
    with open(path / 'run1_0.mcap', 'rb') as fh:
        reader = make_reader(fh)
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        assert summary.statistics.message_count == len(msgs)
        assert summary.chunk_indexes and all(c.compression == 'zstd' for c in summary.chunk_indexes)
        assert all(c.message_index_offsets for c in summary.chunk_indexes)
        schemas = {s.name: s for s in summary.schemas.values()}
        assert set(schemas) == {m[1] for m in msgs}
        assert all(s.encoding == 'ros2msg' for s in schemas.values())
        assert schemas['sensor_msgs/msg/JointState'].data.decode() == full_msg_definition('sensor_msgs/msg/JointState')
        for channel in summary.channels.values():
            assert channel.message_encoding == 'cdr'
            assert channel.metadata['topic_type_hash'] == type_hash(summary.schemas[channel.schema_id].name)
            assert 'reliability: reliable' in channel.metadata['offered_qos_profiles']
        record = {m.name: m.metadata for m in reader.iter_metadata()}['rosbag2']
        assert record['ros_distro'] == 'jazzy'
        assert yaml.safe_load(record['serialized_metadata'])['message_count'] == len(msgs)
        times = {(c.topic, m.log_time): m.publish_time for _s, c, m in reader.iter_messages()}
    assert times == {(m[0], m[3]): m[4] for m in msgs}


def test_round_trip_rosbags(written):
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore
    path, msgs = written
    store = get_typestore(Stores.ROS2_JAZZY)
    expected = _by_topic(msgs)
    got: dict[str, list] = {}
    with Reader(path) as reader:
        assert reader.message_count == len(msgs)
        for conn, timestamp, raw in reader.messages():
            got.setdefault(conn.topic, []).append((timestamp, store.deserialize_cdr(raw, conn.msgtype)))
    for (t, js), exp in zip(got['/joint_states'], expected['/joint_states']):
        assert t == exp[3]
        assert list(js.name) == ['tilt', 'azimuth'] and js.header.frame_id == 'base'
        assert_array_equal(js.position, exp[2].position)
        assert_array_equal(js.effort, exp[2].effort)
    assert [m.data for _t, m in got['/received_power']] == [e[2].data for e in expected['/received_power']]
    assert [m.clock.nanosec for _t, m in got['/clock']] == [e[2].clock.nanosec for e in expected['/clock']]


def test_round_trip_mcap_ros2(written):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    path, msgs = written
    expected = {(m[0], m[3]): m[2] for m in msgs}
    with open(path / 'run1_0.mcap', 'rb') as fh:
        decoded = list(make_reader(fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages())
    assert len(decoded) == len(msgs)
    for _s, channel, message, obj in decoded:
        exp = expected[(channel.topic, message.log_time)]
        if channel.topic == '/signal_source/direction':
            assert (obj.vector.x, obj.vector.y, obj.vector.z) == (exp.vector.x, exp.vector.y, exp.vector.z)
        elif channel.topic == '/effort_controller/commands':
            assert list(obj.data) == list(exp.data) and obj.layout.dim[0].label == 'joint'
        elif channel.topic == '/joint_states':
            assert list(obj.velocity) == list(exp.velocity)


def test_round_trip_own_reader(written):
    path, msgs = written
    by = _by_topic(msgs)
    with BagReader(path) as bag:
        assert bag.custom_data['scenario'] == 'paper'
        assert {t: i.message_count for t, i in bag.topics.items()} == {k: len(v) for k, v in by.items()}
        js = bag.read_series('/joint_states')
        assert_array_equal(js['position'], [m[2].position for m in by['/joint_states']])
        assert_array_equal(js['velocity'], [m[2].velocity for m in by['/joint_states']])
        assert_array_equal(js['effort'], [m[2].effort for m in by['/joint_states']])
        assert_array_equal(js['stamp_ns'], [m[4] for m in by['/joint_states']])
        assert_array_equal(js['log_time'], [m[3] for m in by['/joint_states']])
        assert_array_equal(js['publish_time'], [m[4] for m in by['/joint_states']])
        assert_allclose(js['t'], np.array([m[3] for m in by['/joint_states']]) * 1e-9)
        assert list(js['name']) == ['tilt', 'azimuth']
        power = bag.read_series('/received_power')
        assert_array_equal(power['data'], [m[2].data for m in by['/received_power']])
        cmd = bag.read_series('/effort_controller/commands')
        assert cmd['data'].shape == (len(by['/joint_states']), 2)
        assert_array_equal(cmd['data'], [m[2].data for m in by['/effort_controller/commands']])
        vec = bag.read_series('/signal_source/direction')
        assert_array_equal(vec['vector'], [[m[2].vector.x, m[2].vector.y, m[2].vector.z]
                                           for m in by['/signal_source/direction']])
        clock = bag.read_series('/clock')
        assert_array_equal(clock['clock_ns'], [m[2].clock.sec * 10**9 + m[2].clock.nanosec for m in by['/clock']])
        raw = list(bag.messages(['/received_power']))
        assert [r.data for r in raw] == [serialize(m[2]) for m in by['/received_power']]
        assert [(r.log_time, r.publish_time) for r in raw] == [(m[3], m[4]) for m in by['/received_power']]


@pytest.mark.parametrize('existing', ['dir', 'file'])
def test_refuses_to_overwrite(tmp_path, existing):
    path = tmp_path / 'bag'
    if existing == 'dir':
        path.mkdir()
    else:
        path.write_text('keep me')
    with pytest.raises(BagError, match=f'{path} exists already'):
        BagWriter(path).open()
    assert existing == 'dir' or path.read_text() == 'keep me'


def test_write_to_unknown_topic_names_it(tmp_path):
    with BagWriter(tmp_path / 'b') as bag:
        with pytest.raises(BagError, match='/nope'):
            bag.write('/nope', b'\x00\x01\x00\x00', 1)


def test_unclosed_bag_is_recoverable_up_to_the_last_flush(tmp_path):
    """What a SIGKILL leaves: metadata.yaml from open, every flushed chunk on disk."""
    path = tmp_path / 'crash'
    bag = BagWriter(path, custom_data={'scenario': 'paper'}, chunk_size=2048).open()
    bag.add_topic('/p', 'std_msgs/msg/Float64')
    for i in range(300):
        bag.write('/p', b'\x00\x01\x00\x00' + struct.pack('<d', i), T0 + i)
    bag.flush()
    for i in range(300, 310):                  # in the open chunk: lost on a crash
        bag.write('/p', b'\x00\x01\x00\x00' + struct.pack('<d', i), T0 + i)
    meta = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['custom_data'] == {'scenario': 'paper'}
    assert [t['topic_metadata']['name'] for t in meta['topics_with_message_count']] == ['/p']
    assert scan_mcap(bag.mcap_path).counts == {'/p': 300}
    bag.close()


@pytest.mark.parametrize('chunk_size, n_topics', [(4096, 1), (4096, 3), (768 * 1024, 4)])
def test_fast_path_is_byte_identical_to_the_mcap_writer(tmp_path, chunk_size, n_topics):
    """The per-message fast path (own chunk builder, packed indexes) changes speed only:
    the file equals what mcap's own Writer.add_message makes from the same calls."""
    import io
    import random

    from mcap.writer import CompressionType, Writer

    from antenna_es.bag.schemas import qos_profiles_yaml
    from antenna_es.bag.writer import LIBRARY, McapFile

    rng = random.Random(n_topics)
    topics = [f'/t{i}' for i in range(n_topics)]
    msgs = [(rng.randrange(n_topics), T0 + i * 1000 + rng.randrange(-5000, 5000),
             rng.randbytes(rng.randrange(1, 120))) for i in range(6000)]
    flush_at = {1000, 1001, 4321}
    fast = McapFile(tmp_path / 'fast.mcap', chunk_size=chunk_size)
    specs = [fast.add_topic(t, 'std_msgs/msg/Float64', msgdef='float64 data\n', type_description_hash='RIHS01_x')
             for t in topics]
    writers = [fast.writer_for(spec) for spec in specs]
    for i, (j, t, data) in enumerate(msgs):
        writers[j](data, t, t - 7)
        if i in flush_at:
            fast.flush()
    assert (fast.message_count, fast.start_ns, fast.end_ns) == (len(msgs), min(m[1] for m in msgs),
                                                                 max(m[1] for m in msgs))
    fast.close('meta')

    ref = io.BytesIO()
    writer = Writer(ref, chunk_size=chunk_size, compression=CompressionType.ZSTD)
    writer.start(profile='ros2', library=LIBRARY)
    schema = writer.register_schema('std_msgs/msg/Float64', 'ros2msg', b'float64 data\n')
    ids = [writer.register_channel(t, 'cdr', schema, {'offered_qos_profiles': qos_profiles_yaml([]),
                                                      'topic_type_hash': 'RIHS01_x'}) for t in topics]
    sequence = [0] * n_topics
    for i, (j, t, data) in enumerate(msgs):
        sequence[j] += 1
        writer.add_message(ids[j], t, data, t - 7, sequence[j])
        if i in flush_at:
            writer.flush()
    writer.add_metadata('rosbag2', {'serialized_metadata': 'meta', 'ros_distro': 'jazzy'})
    writer.finish()
    assert (tmp_path / 'fast.mcap').read_bytes() == ref.getvalue()
