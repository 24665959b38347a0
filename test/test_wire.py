"""nodes.wire: the hand-packed CDR of the hot-path messages is what rclpy reads, and back.

rclpy leaves CDR padding bytes uninitialised, so packers are checked by
deserializing their bytes with rclpy (and with the bag layer's decoder), not
by comparing bytes.
"""
from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension, MultiArrayLayout

from antenna_es.bag.cdr import decode, joint_names
from antenna_es.nodes.rclpy_private import raw_publisher
from antenna_es.nodes.wire import JointStateWire, pack_float64, pack_pair, read_clock, read_float64, read_pair

VALUES = [0.0, -0.0, 1.5, -2.25e-300, 1e308, math.inf, -math.inf]


@pytest.mark.parametrize('names', [['tilt', 'azimuth'], ['a'], ['joint_one', 'x', 'yyy'], ['θ1', 'az']])
@pytest.mark.parametrize('frame_id', ['', 'base', 'base_link_xyz'])
def test_joint_state_wire_is_what_rclpy_reads(names, frame_id):
    wire = JointStateWire(names, frame_id)
    n = len(names)
    rng = np.random.default_rng(n)
    for sec, nanosec in [(0, 0), (12, 345), (2**31 - 1, 999_999_999), (-3, 5)]:
        p, v, e = (rng.normal(size=n).tolist() for _ in range(3))
        got = deserialize_message(wire.pack(sec, nanosec, p, v, e), JointState)
        want = JointState(name=names, position=p, velocity=v, effort=e)
        want.header.frame_id = frame_id
        want.header.stamp.sec, want.header.stamp.nanosec = sec, nanosec
        assert got == want
        assert len(wire.pack(sec, nanosec, p, v, e)) == wire.size == len(serialize_message(want))


def test_joint_state_wire_reads_in_the_bag_decoder():
    wire = JointStateWire(['tilt', 'azimuth'])
    msgs = [wire.pack(k, 1000 * k, (0.1 * k, 0.2), (k, -k), (0.5, 0.25 * k)) for k in range(5)]
    buf = np.frombuffer(b''.join(msgs), np.uint8)
    start = np.arange(5, dtype=np.int64) * wire.size
    cols = decode('sensor_msgs/msg/JointState', buf, start, start + wire.size)
    np.testing.assert_array_equal(cols['position'][:, 0], 0.1 * np.arange(5))
    np.testing.assert_array_equal(cols['effort'][:, 1], 0.25 * np.arange(5))
    assert joint_names(msgs[0]) == ['tilt', 'azimuth']


def test_joint_state_wire_wants_one_value_per_joint():
    with pytest.raises(struct.error):
        JointStateWire(['tilt', 'azimuth']).pack(0, 0, (1.0,), (1.0, 2.0), (1.0, 2.0))


@pytest.mark.parametrize('value', VALUES + [math.nan])
def test_float64_both_ways(value):
    got = deserialize_message(pack_float64(value), Float64).data
    back = read_float64(serialize_message(Float64(data=value)))
    for x in (got, back):
        assert (math.isnan(x) and math.isnan(value)) or (x == value and math.copysign(1, x) == math.copysign(1, value))


@pytest.mark.parametrize('sec, nanosec', [(0, 0), (12, 345_678_901), (2 ** 31 - 1, 999_999_999)])
def test_clock_read_as_rclpy_writes_it(sec, nanosec):
    from rosgraph_msgs.msg import Clock
    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = sec, nanosec
    raw = serialize_message(msg)
    assert read_clock(raw) == sec + nanosec * 1e-9
    assert read_clock(raw[:-1]) is None and read_clock(b'\x00\x00\x00\x00' + raw[4:]) is None   # another layout


def test_float64_other_encodings_are_left_to_rclpy():
    assert read_float64(b'\x00\x00\x00\x00' + struct.pack('>d', 1.0)) is None      # big-endian CDR
    assert read_float64(pack_float64(1.0)[:-1]) is None                            # truncated
    assert read_float64(pack_float64(1.0) + b'\x00') is None


@pytest.mark.parametrize('a,b', [(0.0, 0.0), (1.5, -2.5), (math.inf, -1e-300)])
def test_pair_both_ways(a, b):
    assert deserialize_message(pack_pair(a, b), Float64MultiArray).data.tolist() == [a, b]
    assert read_pair(serialize_message(Float64MultiArray(data=[a, b]))) == (a, b)


@pytest.mark.parametrize('msg', [
    Float64MultiArray(data=[1.0]),
    Float64MultiArray(data=[1.0, 2.0, 3.0]),
    Float64MultiArray(data=[]),
    Float64MultiArray(layout=MultiArrayLayout(dim=[MultiArrayDimension(label='j', size=2, stride=2)]),
                      data=[1.0, 2.0]),
], ids=['one', 'three', 'empty', 'with-dim'])
def test_pair_other_layouts_are_left_to_rclpy(msg):
    assert read_pair(serialize_message(msg)) is None


def test_pair_ignores_data_offset_as_the_data_field_does():
    """The plant (like ros2_control's JointGroupEffortController) takes ``data`` as [τ1, τ2]."""
    assert read_pair(serialize_message(Float64MultiArray(layout=MultiArrayLayout(data_offset=1),
                                                         data=[1.0, 2.0]))) == (1.0, 2.0)


def test_pair_big_endian_is_left_to_rclpy():
    raw = b'\x00\x00\x00\x00' + struct.pack('>III4xdd', 0, 0, 2, 1.0, 2.0)
    assert read_pair(raw) is None


def test_raw_publisher_delivers_bytes_and_falls_back(probe):
    """raw_publisher's direct publish_raw reaches a subscriber as the message; anything without rclpy's
    C++ publisher gets its own publish."""
    got = probe.collect(Float64, '/wire_test')
    pub = probe.node.create_publisher(Float64, '/wire_test', 10)
    send = raw_publisher(pub)
    assert getattr(send, '__name__', '') == 'publish_raw'      # the direct path on this rclpy
    probe.spin_until(lambda: pub.get_subscription_count() > 0, 10.0, 'the subscription to match')
    for v in (1.5, -2.0, 3.25):
        send(pack_float64(v))
    probe.spin_until(lambda: len(got) == 3, 10.0, 'three messages')
    assert [m.data for m in got] == [1.5, -2.0, 3.25]

    class Other:                                    # e.g. another rclpy without the private attribute
        def publish(self, msg):
            pass
    other = Other()
    assert raw_publisher(other) == other.publish


def test_joint_values_match_by_name_or_order_and_mark_what_is_missing():
    from sensor_msgs.msg import JointState

    from antenna_es.nodes.wire import joint_values
    msg = JointState(name=['azimuth', 'x', 'tilt'], position=[2.0, 9.0, 1.0], velocity=[0.2, 0.9])
    assert joint_values(msg, ['tilt', 'azimuth']) == ([1.0, 2.0], [pytest.approx(float('nan'), nan_ok=True), 0.2])
    assert joint_values(msg, ['tilt', 'elevation']) is None              # a joint it does not name
    unnamed = JointState(position=[0.5, 0.6, 0.7])
    pos, vel = joint_values(unnamed, ['tilt', 'azimuth'])
    assert pos == [0.5, 0.6] and all(v != v for v in vel)                # in order; no rates: NaN
