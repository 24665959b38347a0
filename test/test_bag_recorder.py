"""bag_recorder as a real process in an isolated domain: exact counts, signals, crash recovery."""
from __future__ import annotations

import signal
import subprocess

import pytest
from numpy.testing import assert_array_equal

from antenna_es.bag import TruncatedBagError
from antenna_es.bag.reader import BagReader
from antenna_es.bag.recover import scan_mcap
from antenna_es.launch import executable_command

N = 300


def _publishers(probe):
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64
    qos = QoSProfile(depth=N, reliability=ReliabilityPolicy.RELIABLE)
    return (probe.node.create_publisher(Float64, '/received_power', qos),
            probe.node.create_publisher(JointState, '/joint_states', qos))


def _publish_all(probe, rec, power, joints):
    from rclpy.duration import Duration
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64
    probe.spin_until(lambda: power.get_subscription_count() > 0 and joints.get_subscription_count() > 0,
                     20.0, 'the recorder to subscribe', [rec])
    for i in range(N):
        power.publish(Float64(data=0.5 * i))
        joints.publish(JointState(name=['tilt', 'azimuth'], position=[0.01 * i, -0.02 * i]))
    assert power.wait_for_all_acked(Duration(seconds=10.0))
    assert joints.wait_for_all_acked(Duration(seconds=10.0))


def test_records_exactly_what_was_published(graph, probe, tmp_path):
    out = tmp_path / 'run1'
    rec = graph.add('bag_recorder', ['-p', f'output:={out}', '-p', 'custom_data:=\'{"scenario": "paper"}\''])
    graph.start()
    power, joints = _publishers(probe)             # appear after the recorder started
    _publish_all(probe, rec, power, joints)
    assert rec.stop(signal.SIGINT, timeout=15.0) == 0
    log = rec.output()
    assert f'to {out}' in log
    assert f'/received_power: {N} messages' in log and f'/joint_states: {N} messages' in log
    with BagReader(out) as bag:
        assert bag.topics['/received_power'].message_count == N
        assert bag.topics['/joint_states'].message_count == N
        assert bag.custom_data == {'scenario': 'paper'}
        assert 'reliability: reliable' in bag.topics['/joint_states'].offered_qos_profiles
        assert bag.topics['/joint_states'].type_description_hash.startswith('RIHS01_')
        p = bag.read_series('/received_power')
        js = bag.read_series('/joint_states')
    assert_array_equal(p['data'], [0.5 * i for i in range(N)])
    assert_array_equal(js['position'], [[0.01 * i, -0.02 * i] for i in range(N)])
    assert (p['publish_time'] <= p['log_time']).all()
    assert (p['log_time'] - p['publish_time']).max() < 5e9


def test_sigterm_and_topic_selection(graph, probe, tmp_path):
    out = tmp_path / 'only_power'
    rec = graph.add('bag_recorder', ['-p', f'output:={out}', '-p', 'topics:=[received_power]'])
    graph.start()
    power, joints = _publishers(probe)
    from rclpy.duration import Duration
    from std_msgs.msg import Float64
    probe.spin_until(lambda: power.get_subscription_count() > 0, 20.0, 'the recorder to subscribe', [rec])
    for i in range(N):
        power.publish(Float64(data=float(i)))
    assert power.wait_for_all_acked(Duration(seconds=10.0))
    assert joints.get_subscription_count() == 0
    assert rec.stop(signal.SIGTERM, timeout=15.0) == 0
    with BagReader(out) as bag:
        assert {t: i.message_count for t, i in bag.topics.items()} == {'/received_power': N}


def test_sigkill_then_recover(graph, probe, tmp_path):
    out = tmp_path / 'crash'
    rec = graph.add('bag_recorder', ['-p', f'output:={out}', '-p', 'flush_period:=0.2',
                                     '-p', 'topics:=[/received_power, /joint_states]'])
    graph.start()
    power, joints = _publishers(probe)
    _publish_all(probe, rec, power, joints)
    mcap = out / 'crash_0.mcap'
    expected = {'/received_power': N, '/joint_states': N}
    probe.spin_until(lambda: scan_mcap(mcap).counts == expected, 10.0, 'a flushed chunk with everything', [rec])
    rec.send(signal.SIGKILL)
    rec.proc.wait(5.0)
    with pytest.raises(TruncatedBagError, match='antenna-es bag recover'):
        BagReader(out).open()
    result = subprocess.run(executable_command('antenna-es') + ['bag', 'recover', str(out)],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert 'crash_0.mcap.truncated' in result.stdout
    with BagReader(out) as bag:
        assert {t: i.message_count for t, i in bag.topics.items()} == expected
        assert_array_equal(bag.read_series('/received_power')['data'], [0.5 * i for i in range(N)])


def _run_recorder(graph, params, timeout=30.0):
    cmd = executable_command('bag_recorder') + ['--ros-args'] + [x for p in params for x in ('-p', p)]
    return subprocess.run(cmd, env=graph.env, capture_output=True, text=True, timeout=timeout)


@pytest.mark.parametrize('case', ['missing_output', 'existing_output', 'bad_custom_data'])
def test_bad_parameters_exit_2_with_one_error_line(graph, tmp_path, case):
    existing = tmp_path / 'exists'
    existing.mkdir()
    params = {'missing_output': [],
              'existing_output': [f'output:={existing}'],
              'bad_custom_data': [f'output:={tmp_path / "new"}', 'custom_data:=\'[1, 2]\'']}[case]
    result = _run_recorder(graph, params)
    assert result.returncode == 2, result.stderr
    errors = [line for line in (result.stdout + result.stderr).splitlines() if line.startswith('error:')]
    assert len(errors) == 1 and 'Traceback' not in result.stderr
    name = {'missing_output': "'output'", 'existing_output': "'output'", 'bad_custom_data': "'custom_data'"}[case]
    assert name in errors[0]
    if case == 'existing_output':
        assert str(existing) in errors[0]
    assert not (tmp_path / 'new').exists()


BURST = 2500


def test_burst_over_four_topics_is_recorded_without_loss(graph, probe, tmp_path):
    """A burst of 4 x BURST messages published as fast as the probe can (~10 k msg/s):
    every message is in the bag, in order, with small chunks so many fill during the burst."""
    from rclpy.duration import Duration
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, Float64MultiArray

    topics = {'/joint_states': JointState, '/received_power': Float64,
              '/effort_controller/commands': Float64MultiArray, '/clock': Clock}
    out = tmp_path / 'burst'
    rec = graph.add('bag_recorder', ['-p', f'output:={out}', '-p', 'chunk_size:=65536',
                                     '-p', f'topics:=[{",".join(topics)}]'])
    graph.start()
    qos = QoSProfile(depth=BURST, reliability=ReliabilityPolicy.RELIABLE)
    pubs = {t: probe.node.create_publisher(cls, t, qos) for t, cls in topics.items()}
    probe.spin_until(lambda: all(p.get_subscription_count() > 0 for p in pubs.values()), 20.0,
                     'the recorder to subscribe to all four topics', [rec])
    js, power, cmd, clock = JointState(name=['tilt', 'azimuth']), Float64(), Float64MultiArray(), Clock()
    for i in range(BURST):
        js.position = [0.001 * i, -0.001 * i]
        power.data = float(i)
        cmd.data = [float(i), -float(i)]
        clock.clock.sec, clock.clock.nanosec = i // 500, (i % 500) * 2_000_000
        for topic, msg in zip(topics, (js, power, cmd, clock)):
            pubs[topic].publish(msg)
    for topic, pub in pubs.items():
        assert pub.wait_for_all_acked(Duration(seconds=15.0)), f'{topic} not acknowledged'
    assert rec.stop(signal.SIGINT, timeout=20.0) == 0
    log = rec.output()
    for topic in topics:
        assert f'{topic}: {BURST} messages' in log
    with BagReader(out) as bag:
        assert {t: i.message_count for t, i in bag.topics.items()} == dict.fromkeys(topics, BURST)
        assert_array_equal(bag.read_series('/received_power')['data'], range(BURST))
        assert_array_equal(bag.read_series('/effort_controller/commands')['data'][:, 0], range(BURST))
        assert_array_equal(bag.read_series('/joint_states')['position'][:, 0], [0.001 * i for i in range(BURST)])


def test_write_failure_keeps_what_was_written_and_exits_1(graph, probe, tmp_path):
    """The bag's file hits a size limit (as a full disk would) while recording: one error line,
    exit 1, no traceback, and the chunks written before are in the file (recoverable)."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64
    out = tmp_path / 'full'
    rec_cmd = executable_command('bag_recorder') + ['--ros-args', '-p', f'output:={out}', '-p', 'chunk_size:=1024',
                                                    '-p', 'flush_period:=0.05', '-p', 'topics:=[/received_power]']
    # bash's ulimit -f counts 1024-byte blocks; Python ignores SIGXFSZ, so a write past it fails with EFBIG
    rec = graph.add('bag_recorder', cmd=['bash', '-c', 'ulimit -f 48 && exec "$@"', 'bash', *rec_cmd])
    graph.start()
    power = probe.node.create_publisher(Float64, '/received_power',
                                        QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    probe.spin_until(lambda: power.get_subscription_count() > 0, 20.0, 'the recorder to subscribe', [rec])
    sent = 0

    def failed() -> bool:
        nonlocal sent
        for _ in range(50):
            power.publish(Float64(data=float(sent)))
            sent += 1
        return rec.poll() is not None
    probe.spin_until(failed, 30.0, lambda: f'the recorder to fail ({sent} sent)')
    log = rec.output()
    assert rec.returncode == 1, log
    assert 'Traceback' not in log
    stopped = [line for line in log.splitlines() if 'recording stopped:' in line]
    assert len(stopped) == 1 and 'OSError' in stopped[0] and '[ERROR]' in stopped[0], log
    assert '/received_power: ' in log                     # the count is logged even though closing failed
    assert scan_mcap(out / 'full_0.mcap').counts.get('/received_power', 0) > 100
