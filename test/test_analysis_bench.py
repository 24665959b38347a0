"""antenna-es bench analysis: the benchmark bag decodes to the simulated values; caching; the rows."""
from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from antenna_es.analysis.bag_adapter import load_run
from antenna_es.bag.reader import BagReader
from antenna_es.bench import analysis as bench


def test_payloads_are_what_rclpy_deserialises():
    deserialize = pytest.importorskip('rclpy.serialization').deserialize_message
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, Float64MultiArray
    rng = np.random.default_rng(1)
    s = {'t': np.array([0.0, 1.234567891]), 'theta': rng.standard_normal((2, 2)),
         'theta_dot': rng.standard_normal((2, 2)), 'tau': rng.standard_normal((2, 2)), 'power': rng.standard_normal(2)}
    blobs = bench._payloads(s)
    for k in range(2):
        def msg(topic, cls, k=k):
            blob, size = blobs[topic]
            return deserialize(blob[k * size:(k + 1) * size], cls)
        js = msg('/joint_states', JointState)
        assert list(js.name) == ['tilt', 'azimuth'] and js.header.frame_id == ''
        assert (js.header.stamp.sec, js.header.stamp.nanosec) == ((0, 0), (1, 234567891))[k]
        assert_array_equal(js.position, s['theta'][k])
        assert_array_equal(js.velocity, s['theta_dot'][k])
        assert_array_equal(js.effort, [0.0, 0.0])
        assert msg('/clock', Clock).clock.nanosec == (0, 234567891)[k]
        assert msg('/received_power', Float64).data == s['power'][k]
        assert_array_equal(msg('/effort_controller/commands', Float64MultiArray).data, s['tau'][k])


def test_cached_bag_is_built_once_and_analysable(tmp_path):
    path, write_s = bench.cached_bag(2002, tmp_path)        # rounded down to whole samples
    assert write_s is not None and path.parent == tmp_path
    assert bench.cached_bag(2002, tmp_path) == (path, None)
    with BagReader(path) as bag:
        assert bag.message_count == 2000
        assert {t: i.msgtype for t, i in bag.topics.items()} == bench.BAG_TOPICS
    run = load_run(path)
    assert run.scenario is not None and run.scenario.name == 'paper'
    al = run.aligned()
    assert len(al.t) == 500 and al.has_tau
    assert_allclose(np.diff(al.t), 1 / bench.RATE_HZ, atol=1e-9)
    assert np.isfinite(al.theta).all() and np.isfinite(al.power).all()
    (path / f'{path.name}_0.mcap').write_bytes(b'')         # damaged cache: rebuilt, not trusted
    again, write_s = bench.cached_bag(2002, tmp_path)
    assert again == path and write_s is not None
    assert not [p for p in tmp_path.iterdir() if p.name.startswith('.')]


def test_rows(tmp_path, monkeypatch):
    pytest.importorskip('rosbags')
    pytest.importorskip('mcap_ros2')
    monkeypatch.setattr(bench, 'QUICK_MESSAGES', 4000)
    monkeypatch.setattr(bench, 'CACHE_DIR', tmp_path)
    monkeypatch.setattr(bench, 'ROSBAGS_MESSAGES', 500)
    monkeypatch.setattr(bench, 'MCAP_ROS2_MESSAGES', 200)
    from antenna_es.bench import load_plugins
    rows = load_plugins()['analysis'](True)
    main, info = rows
    assert main['figure'].startswith('messages/s decoded for metrics (4000 msgs')
    assert main['goal'] == '>= 1e6, >= 3x rosbags' and main['baseline_label'].startswith('rosbags')
    assert main['met'] == (main['value'] >= 1e6 and main['ratio'] >= 3)
    assert info['met'] is None and info['baseline_label'].startswith('mcap_ros2')
    assert main['value'] >= main['median'] > 0 and main['repeats'] == len(main['decode_s']) == 5
