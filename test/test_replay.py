"""antenna-es replay / bag_player as real processes: timing at rate 1 and 2, --topics, --clock, SIGINT, bad input."""
from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from antenna_es.cli import main as cli_main

T0 = 1_700_000_000_000_000_000
EXE = str(Path(sys.prefix) / 'bin' / 'antenna-es')


def _gaps_ms() -> np.ndarray:
    """Recorded inter-message gaps of /received_power: 20 ms steps, one 150 ms hole, one 5 ms burst."""
    gaps = np.full(29, 20.0)
    gaps[10] = 150.0
    gaps[20] = 5.0
    return gaps


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    from antenna_es.bag import BagWriter
    path = tmp_path_factory.mktemp('replay') / 'run'
    reliable = [{'history': 'keep_last', 'depth': 10, 'reliability': 'reliable', 'durability': 'volatile'}]
    times = T0 + np.concatenate([[0.0], np.cumsum(_gaps_ms())]).astype(np.int64) * 1_000_000
    with BagWriter(path) as w:
        w.add_topic('/received_power', 'std_msgs/msg/Float64', offered_qos_profiles=reliable)
        w.add_topic('/joint_states', 'sensor_msgs/msg/JointState', offered_qos_profiles=reliable)
        for i, t in enumerate(times):
            w.write('/received_power', serialize_message(Float64(data=float(i))), int(t))
            w.write('/joint_states', serialize_message(JointState(name=['tilt', 'azimuth'],
                                                                   position=[0.1 * i, 0.0])), int(t) + 1_000)
    return path, times


def _timed(probe, msg_type, topic):
    """(send time, message) of every message: the sender's DDS source timestamp (s, system clock),
    so the pacing measured is the player's, not when the probe's executor got round to a callback."""
    got: list = []
    probe.node.create_subscription(msg_type, topic,
                                   lambda m, info: got.append((info['source_timestamp'] * 1e-9, m)), 100)
    return got


def _replay(graph, bag_path, *extra, name='replay'):
    node = graph.add(name, cmd=[EXE, 'replay', str(bag_path), '--wait-for-subscribers', '10', *extra])
    node.start()
    return node


@pytest.mark.parametrize('rate', [1.0, 2.0])
def test_timing_and_topic_filter(graph, probe, bag, rate):
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64
    path, times = bag
    power = _timed(probe, Float64, '/received_power')
    joints = _timed(probe, JointState, '/joint_states')
    node = _replay(graph, path, '--rate', str(rate), '--topics', '/received_power')
    probe.spin_until(lambda: node.poll() is not None, 30.0, 'replay to finish')
    probe.spin_until(lambda: len(power) == len(times), 5.0, 'every /received_power message')
    assert node.returncode == 0, node.output()
    assert joints == []                                     # --topics filtered it out
    assert [m.data for _, m in power] == [float(i) for i in range(len(times))]   # the recorded values, in order
    arrival = np.array([t for t, _ in power])              # send times
    got_ms = np.diff(arrival) * 1e3
    want_ms = _gaps_ms() / rate
    err = np.abs(got_ms - want_ms)
    # shared, loaded 2-core machine (sender and receiver both scheduled): median within 3 ms,
    # every gap within 20 ms, total span within 3 %
    assert np.median(err) < 3.0, (got_ms, want_ms)
    assert err.max() < 20.0, (got_ms, want_ms)
    assert abs((arrival[-1] - arrival[0]) * 1e3 - want_ms.sum()) < 0.03 * want_ms.sum() + 5.0
    assert got_ms[10] > 0.8 * want_ms[10]                  # the hole is kept


def test_clock_from_bag_time(graph, probe, bag):
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64
    path, times = bag
    from sensor_msgs.msg import JointState
    clocks = _timed(probe, Clock, '/clock')
    power = _timed(probe, Float64, '/received_power')
    _timed(probe, JointState, '/joint_states')
    node = _replay(graph, path, '--clock', '--rate', '4', '--clock-frequency', '200')
    probe.spin_until(lambda: node.poll() is not None, 30.0, 'replay to finish')
    probe.spin_until(lambda: len(power) == len(times), 5.0, 'every /received_power message')
    assert node.returncode == 0, node.output()
    ns = np.array([m.clock.sec * 1_000_000_000 + m.clock.nanosec for _, m in clocks])
    assert len(ns) > 10
    assert np.all(np.diff(ns) >= 0)                        # bag time never runs backwards
    assert ns[0] >= times[0] and ns[-1] == times[-1] + 1_000   # ends at the bag's last log time
    wall = np.array([t for t, _ in clocks])
    speed = (ns[-1] - ns[0]) * 1e-9 / (wall[-1] - wall[0])
    assert 3.0 < speed < 5.0                               # bag time runs at --rate × wall time


def test_sigint_exits_0(graph, probe, bag):
    from std_msgs.msg import Float64
    path, _ = bag
    from sensor_msgs.msg import JointState
    power = _timed(probe, Float64, '/received_power')
    _timed(probe, JointState, '/joint_states')
    node = _replay(graph, path, '--loop')
    probe.spin_until(lambda: len(power) >= 5, 20.0, 'playback to start', processes=[node])
    assert node.stop(signal.SIGINT, timeout=10.0) == 0, node.output()
    assert 'Traceback' not in node.output()


def test_bag_player_node_parameters(graph, probe, bag):
    """The node itself (ros2 run antenna_es bag_player): start/duration window through ROS parameters."""
    from std_msgs.msg import Float64
    path, times = bag
    power = _timed(probe, Float64, '/received_power')
    node = graph.add('bag_player', ['-p', f'bag:={path}', '-p', 'rate:=4', '-p', 'start:=0.1',
                                    '-p', 'duration:=0.25', '-p', 'wait_for_subscribers:=10.0',
                                    '-p', "topics:=['/received_power']"])
    node.start()
    probe.spin_until(lambda: node.poll() is not None, 30.0, 'bag_player to finish')
    assert node.returncode == 0, node.output()
    rel = (times - times[0]) * 1e-9
    want = [float(i) for i in np.flatnonzero((rel >= 0.1 - 1e-9) & (rel <= 0.35 + 1e-9))]
    probe.spin_until(lambda: len(power) == len(want), 5.0, 'the window\'s messages')
    assert [m.data for _, m in power] == want


# --------------------------------------------------------------------------
# bad input: one error line naming the path or topic, exit 2 (no ROS graph needed)
# --------------------------------------------------------------------------
def test_bad_input(bag, tmp_path, capsys):
    path, _ = bag
    (tmp_path / 'empty').mkdir()
    (tmp_path / 'junk.mcap').write_bytes(b'\x00' * 100)
    trunc = tmp_path / 'trunc.mcap'
    data = next(path.glob('*.mcap')).read_bytes()
    trunc.write_bytes(data[:len(data) // 2])
    cases = [
        ([str(tmp_path / 'missing')], 'missing does not exist'),
        ([str(tmp_path / 'empty')], 'not a rosbag2 bag'),
        ([str(tmp_path / 'junk.mcap')], 'not an MCAP file'),
        ([str(trunc)], 'antenna-es bag recover'),
        ([str(path), '--topics', '/nope'], 'topic /nope is not in'),
    ]
    before = signal.getsignal(signal.SIGINT)
    for argv, expect in cases:
        assert cli_main(['replay', *argv]) == 2, argv
        lines = capsys.readouterr().err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith('error: ') and expect in lines[0], (argv, lines)
    assert signal.getsignal(signal.SIGINT) is before        # the in-process node put the handlers back
    with pytest.raises(SystemExit) as exc:                 # argparse: usage + one error line
        cli_main(['replay', str(path), '--rate', '0'])
    assert exc.value.code == 2
    assert "error: argument --rate: '0' must be > 0" in capsys.readouterr().err


@pytest.mark.parametrize('how', ['replay', 'bag_player'])
def test_damage_found_during_playback_is_one_error_line(graph, bag, tmp_path, how):
    """A chunk that opens fine but cannot be decompressed is found by the playing thread: still a
    bad bag, so one error line naming it and exit 2, as when the damage is found at start."""
    import shutil
    path, _ = bag
    damaged = tmp_path / 'damaged'
    shutil.copytree(path, damaged)
    mcap = next(damaged.glob('*.mcap'))
    data = bytearray(mcap.read_bytes())
    data[data.find(b'\x28\xb5\x2f\xfd') + 8] ^= 0xFF        # inside the first zstd frame
    mcap.write_bytes(bytes(data))
    cmd = ([EXE, 'replay', str(damaged)] if how == 'replay' else
           [str(Path(sys.prefix) / 'bin' / 'bag_player'), '--ros-args', '-p', f'bag:={damaged}'])
    proc = subprocess.run(cmd, env=graph.env, capture_output=True, text=True, timeout=30)
    assert proc.returncode == 2, proc.stderr
    errors = [line for line in proc.stderr.splitlines() if line.startswith('error:')]
    assert len(errors) == 1 and 'is damaged' in errors[0] and 'antenna-es bag recover' in errors[0], proc.stderr
    assert 'Traceback' not in proc.stderr


@pytest.mark.parametrize('param, line', [
    ('rate:=-2', "parameter 'rate' = -2 is not allowed; it must be a finite number > 0"),
    ('clock_frequency:=0', "parameter 'clock_frequency' = 0 is not allowed; it must be a finite number > 0, Hz"),
    ('start:=-1.5', "parameter 'start' = -1.5 is not allowed; it must be a finite number >= 0, s"),
    ('wait_for_subscribers:=nan',
     "parameter 'wait_for_subscribers' = nan is not allowed; it must be a finite number >= 0, s"),
    ("topics:=[1, 2]", "parameter 'topics' = [1, 2] is not allowed; it must be a list of strings"),
    ("bag:=''", "parameter 'bag' is required: a bag directory or .mcap file"),
])
def test_bag_player_bad_parameter_one_line(bag, param, line):
    path, _ = bag
    exe = str(Path(sys.prefix) / 'bin' / 'bag_player')
    given = [] if param.startswith('bag:=') else ['-p', f'bag:={path}']
    proc = subprocess.run([exe, '--ros-args', *given, '-p', param],
                          capture_output=True, text=True, timeout=30)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [f'error: {line}']
