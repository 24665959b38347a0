"""antenna-es analyze on a real gimbal's bag: default topics, no source direction, another writer.

The bags are written by rosbags' own writer (rosbag2 v9, MCAP), as a recorder other than this
project's would: no custom_data, publish time = log time.  Joint states at 200 Hz, a receiver at
about 100 Hz and a controller at about 250 Hz, each on its own jittered wall clock, so that holding
the power and torque at each joint state is exercised.  Every expected figure is computed here from
the arrays written, with plain loops and numpy, not with the analysis functions.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from antenna_es.cli import main as cli_main

pytest.importorskip('rosbags')

T0 = 1_750_000_000_000_000_000          # wall clock of the recording, ns since epoch
DURATION = 14.0                          # s: longer than the 10 s window of the final figures
WINDOW = 10.0
THETA_D = (0.8, 1.2)                     # where the beam peak is (known to the test only)


def _wall(rng, rate: float, jitter: float) -> np.ndarray:
    """Sample times, ns from T0, at ``rate`` Hz with each one off by up to ``jitter`` of a period."""
    n = int(DURATION * rate)
    t = np.arange(n) / rate + rng.uniform(-jitter, jitter, n) / rate
    return np.sort(np.round(t * 1e9).astype(np.int64)) + 10_000_000


def make_gimbal_data(seed: int = 7) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    js = _wall(rng, 200.0, 0.1)
    rx = _wall(rng, 100.0, 0.2) + 50_000_000            # the receiver's first sample 50 ms late
    cmd = _wall(rng, 250.0, 0.2)
    t_js = (js - js[0]) * 1e-9
    theta = np.stack([THETA_D[0] + 0.3 * np.exp(-t_js / 3) * np.cos(2 * t_js) + 0.004 * np.sin(40 * t_js),
                      THETA_D[1] - 0.2 * np.exp(-t_js / 4) + 0.004 * np.cos(40 * t_js)], axis=-1)
    # power at the receiver's sample times: gaussian beam, 0.5 rad wide, -60 dBm peak, 0.05 dB noise
    k = np.clip(np.searchsorted(js, rx) - 1, 0, js.size - 1)
    b = np.stack([np.sin(theta[k, 0]) * np.cos(theta[k, 1]), np.sin(theta[k, 0]) * np.sin(theta[k, 1]),
                  np.cos(theta[k, 0])], axis=-1)
    d = np.array([np.sin(THETA_D[0]) * np.cos(THETA_D[1]), np.sin(THETA_D[0]) * np.sin(THETA_D[1]),
                  np.cos(THETA_D[0])])
    alpha = np.arccos(np.clip(b @ d, -1, 1))
    power = -60.0 - 12.0 * (alpha / 0.5) ** 2 + rng.normal(0.0, 0.05, rx.size)
    tau = np.stack([0.02 * np.sin(2 * np.pi * 50 * cmd * 1e-9), 0.01 * np.cos(2 * np.pi * 50 * cmd * 1e-9)],
                   axis=-1) + rng.normal(0.0, 0.001, (cmd.size, 2))
    age = rng.integers(2_000_000, 8_000_000, rx.size)            # receiver sample → recorder, ns
    return {'js_log': js + 300_000, 'js_stamp': js, 'theta': theta, 'rx_log': rx + age, 'rx_stamp': rx,
            'age': age, 'power': power, 'cmd_log': cmd + 150_000, 'tau': tau}


def write_gimbal_bag(path: Path, data: dict[str, np.ndarray], power_type: str = 'plain') -> None:
    """The data as a rosbags-written bag: /joint_states, /effort_controller/commands and the power,
    as std_msgs/Float64 on /received_power (``plain``) or PointStamped on /received_power_stamped."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    JointState, Header = store.types['sensor_msgs/msg/JointState'], store.types['std_msgs/msg/Header']
    Time = store.types['builtin_interfaces/msg/Time']
    Float64, Float64MultiArray = store.types['std_msgs/msg/Float64'], store.types['std_msgs/msg/Float64MultiArray']
    MultiArrayLayout = store.types['std_msgs/msg/MultiArrayLayout']
    PointStamped, Point = store.types['geometry_msgs/msg/PointStamped'], store.types['geometry_msgs/msg/Point']

    def stamp(ns: int):
        return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))

    msgs = []
    for ns, log, th in zip(data['js_stamp'], data['js_log'], data['theta']):
        msgs.append((int(T0 + log), '/joint_states', JointState(
            header=Header(stamp=stamp(T0 + ns), frame_id='base'), name=['tilt', 'azimuth'],
            position=th.astype(float), velocity=np.zeros(2), effort=np.zeros(0))))
    for ns, log, p in zip(data['rx_stamp'], data['rx_log'], data['power']):
        if power_type == 'plain':
            msgs.append((int(T0 + log), '/received_power', Float64(data=float(p))))
        else:
            msgs.append((int(T0 + log), '/received_power_stamped', PointStamped(
                header=Header(stamp=stamp(T0 + ns), frame_id='receiver'), point=Point(x=float(p), y=0.0, z=0.0))))
    for log, tau in zip(data['cmd_log'], data['tau']):
        msgs.append((int(T0 + log), '/effort_controller/commands', Float64MultiArray(
            layout=MultiArrayLayout(dim=[], data_offset=0), data=tau.astype(float))))
    msgs.sort(key=lambda m: m[0])
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {}
        for _, topic, msg in msgs:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msg.__msgtype__, typestore=store)
        for log, topic, msg in msgs:
            writer.write(conns[topic], log, store.serialize_cdr(msg, msg.__msgtype__))


# --- what the test expects, from the arrays written --------------------------------------------
def held(sample_log: np.ndarray, msg_log: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each joint state k: the last message received before joint state k+1 (docs/analysis.md),
    and whether there was one."""
    out = np.zeros((sample_log.size,) + values.shape[1:])
    ok = np.zeros(sample_log.size, dtype=bool)
    j = -1
    for k in range(sample_log.size):
        nxt = sample_log[k + 1] if k + 1 < sample_log.size else np.iinfo(np.int64).max
        while j + 1 < msg_log.size and msg_log[j + 1] < nxt:
            j += 1
        if j >= 0:
            out[k], ok[k] = values[j], True
    return out, ok


def expected(data: dict[str, np.ndarray]) -> dict[str, object]:
    power, ok = held(data['js_log'], data['rx_log'], data['power'])
    tau, tau_ok = held(data['js_log'], data['cmd_log'], data['tau'])
    tau[~tau_ok] = 0.0
    t = (data['js_stamp'][ok] - data['js_stamp'][ok][0]) * 1e-9
    power, tau, theta = power[ok], tau[ok], data['theta'][ok]
    last = t >= t[-1] - WINDOW
    dt = np.diff(t)

    def within(x, tol):                  # time fraction, each sample held until the next
        return float(np.sum(dt[np.abs(x[:-1]) <= tol]) / (t[-1] - t[0]))

    def rate(log):
        period = np.diff(log) * 1e-9
        return (log.size - 1) / ((log[-1] - log[0]) * 1e-9), period.std(), int(np.sum(period > 1.5 * np.median(period)))

    loss = power.max() - power
    t_skip = (data['js_stamp'][ok][0] - data['js_stamp'][0]) * 1e-9     # the samples before the first power
    return {'t': t, 't_skip': t_skip, 'theta': theta, 'power': power, 'tau': tau, 'last': last,
            'power_max': power.max(), 'power_min': power.min(), 'power_final': power[last].mean(),
            'loss_final': loss[last].mean(), 'loss_max': loss.max(), 'loss_mean': loss.mean(),
            'within_1db': within(loss, 1.0), 'within_3db': within(loss, 3.0),
            'torque_rms': np.sqrt(np.mean(tau ** 2, axis=0)), 'torque_peak': np.abs(tau).max(axis=0),
            'rx': rate(data['rx_log']), 'cmd': rate(data['cmd_log']), 'within': within}


def alpha_to(theta: np.ndarray, direction: np.ndarray) -> np.ndarray:
    b = np.stack([np.sin(theta[:, 0]) * np.cos(theta[:, 1]), np.sin(theta[:, 0]) * np.sin(theta[:, 1]),
                  np.cos(theta[:, 0])], axis=-1)
    return np.arccos(np.clip(np.sum(b * direction, axis=-1), -1.0, 1.0))


@pytest.fixture(scope='module')
def gimbal(tmp_path_factory):
    root = tmp_path_factory.mktemp('gimbal')
    data = make_gimbal_data()
    for kind in ('plain', 'stamped'):
        write_gimbal_bag(root / kind, data, kind)
    return data, expected(data), root


def _analyze(bag: Path, out: Path, *options: str) -> dict:
    assert cli_main(['analyze', str(bag), '--out', str(out), *options]) == 0
    return json.loads((out / 'analysis.json').read_text())


def test_a_bag_without_direction_gets_every_figure_that_needs_no_source(gimbal, tmp_path, capsys):
    data, want, root = gimbal
    doc = _analyze(root / 'plain', tmp_path / 'o', '--power-unit', 'dBm')
    printed = capsys.readouterr().out
    m = doc['bags'][0]
    assert m['source_from'] is None and m['scenario'] is None and m['mode'] is None
    for key in ('convergence_time_s', 'final_error_rad', 'rms_error_rad', 'pointing_error_final_rad',
                'pointing_error_max_rad', 'time_within_pointing_tol'):
        assert m[key] is None, key
    assert m['samples'] == want['t'].size and m['power_unit'] == 'dBm'
    assert_allclose([m['power_max'], m['power_min'], m['power_final']],
                    [want['power_max'], want['power_min'], want['power_final']], rtol=1e-12)
    # loss in dB below the observed peak
    assert m['power_peak'] == want['power_max'] and m['power_peak_from'] == 'observed maximum'
    assert_allclose([m['power_loss_final_db'], m['power_loss_max_db'], m['power_loss_mean_db']],
                    [want['loss_final'], want['loss_max'], want['loss_mean']], rtol=1e-9)
    assert m['power_loss_min_db'] == 0.0
    assert_allclose([m['time_within_1db_of_peak'], m['time_within_3db_of_peak']],
                    [want['within_1db'], want['within_3db']], rtol=1e-12)
    assert_allclose(m['torque_rms_Nm'], want['torque_rms'], rtol=1e-12)
    assert_allclose(m['torque_peak_Nm'], want['torque_peak'], rtol=1e-12)
    # controller and receiver on the receive times (rosbags stores no send times), wall time
    rate, jitter, gaps = want['cmd']
    ctrl = m['controller']
    assert ctrl['time_base'] == 'wall' and ctrl['time_source'] == 'log time (receive)'
    assert ctrl['nominal_rate_hz'] is None and ctrl['final_zero_command'] is False
    assert_allclose([m['controller_rate_hz'], m['controller_jitter_s']], [rate, jitter], rtol=1e-9)
    assert ctrl['gaps'] == gaps
    rate, jitter, gaps = want['rx']
    rx = m['receiver']
    assert rx['topic'] == '/received_power' and rx['time_base'] == 'wall'
    assert_allclose([m['receiver_rate_hz'], m['receiver_jitter_s']], [rate, jitter], rtol=1e-9)
    assert rx['count'] == data['power'].size and rx['gaps'] == gaps
    assert rx['missing_estimate'] is None          # a receiver at its own rate: no count against the joint states
    assert rx['latency'] is None and 'unstamped' in rx['latency_note']
    # what was left out, and why, in the JSON and in the printed report
    [left] = m['left_out']
    assert 'pointing_error_final_rad' in left['metrics'] and 'power_final' not in left['metrics']
    assert sorted(left['figures']) == ['error_trajectories.png', 'pointing_error.png']
    assert 'no source direction' in left['reason'] and '--source TH1 TH2 or --scenario NAME' in left['reason']
    assert 'plain: left out' in printed and 'no source direction' in printed
    assert sorted(Path(p).name for p in doc['figures']) == ['power_and_torque.png', 'power_loss.png',
                                                            'sphere_paths.png']


def test_without_a_unit_the_power_is_paper_units_and_the_report_says_so(gimbal, tmp_path, capsys):
    _, want, root = gimbal
    m = _analyze(root / 'plain', tmp_path / 'o', '--no-figures')['bags'][0]
    assert m['power_unit'] == 'paper' and m['power_loss_final_db'] is None
    assert_allclose(m['power_max'], want['power_max'], rtol=1e-12)
    reasons = [item['reason'] for item in m['left_out']]
    assert len(reasons) == 2 and 'unit is unknown' in reasons[1] and '--power-unit dBm' in reasons[1]
    assert '--power-unit dBm' in capsys.readouterr().out


def test_a_given_peak_sets_the_loss(gimbal, tmp_path):
    _, want, root = gimbal
    m = _analyze(root / 'plain', tmp_path / 'o', '--peak-dbm', '-59.9', '--no-figures')['bags'][0]
    assert m['power_unit'] == 'dBm' and m['power_peak'] == -59.9 and m['power_peak_from'] == 'given'
    assert_allclose(m['power_loss_final_db'], -59.9 - want['power_final'], rtol=1e-9)
    assert_allclose(m['power_loss_min_db'], -59.9 - want['power_max'], rtol=1e-9)
    assert_allclose(m['time_within_3db_of_peak'], want['within'](-59.9 - want['power'], 3.0), rtol=1e-12)


def test_a_stamped_receiver_gives_the_power_and_the_sample_age(gimbal, tmp_path):
    data, want, root = gimbal
    m = _analyze(root / 'stamped', tmp_path / 'o', '--power-unit', 'dBm', '--no-figures')['bags'][0]
    assert_allclose([m['power_max'], m['power_final']], [want['power_max'], want['power_final']], rtol=1e-12)
    rx = m['receiver']
    assert rx['topic'] == '/received_power_stamped'
    age = data['age'] * 1e-9
    lat = rx['latency']
    assert lat['topic'] == '/received_power_stamped' and lat['count'] == age.size
    assert_allclose([lat['p50'], lat['p99'], lat['max'], lat['min']],
                    [np.percentile(age, 50), np.percentile(age, 99), age.max(), age.min()], atol=1e-9)
    assert_allclose([m['receiver_latency_p50_s'], m['receiver_latency_p99_s']], [lat['p50'], lat['p99']])
    assert rx['latency_note'] is None


def test_source_angles_give_the_pointing_figures(gimbal, tmp_path, capsys):
    _, want, root = gimbal
    m = _analyze(root / 'plain', tmp_path / 'o', '--source', *map(repr, THETA_D), '--power-unit', 'dBm')['bags'][0]
    assert m['source_from'] == '--source 0.8 1.2' and m['left_out'] == []
    d = np.array([np.sin(THETA_D[0]) * np.cos(THETA_D[1]), np.sin(THETA_D[0]) * np.sin(THETA_D[1]),
                  np.cos(THETA_D[0])])
    alpha = alpha_to(want['theta'], d)
    last = want['last']
    assert_allclose([m['pointing_error_final_rad'], m['pointing_error_max_rad']],
                    [alpha[last].mean(), alpha.max()], rtol=1e-9)
    assert_allclose(m['final_error_rad'], (want['theta'][last] - THETA_D).mean(axis=0), rtol=1e-9, atol=1e-12)
    # the figures that need no source are the same as without one
    assert_allclose(m['power_loss_final_db'], want['loss_final'], rtol=1e-9)
    printed = capsys.readouterr().out
    assert 'plain: source from --source 0.8 1.2' in printed and 'left out' not in printed
    assert 'error_trajectories.png' in ' '.join(json.loads((tmp_path / 'o' / 'analysis.json').read_text())['figures'])


def test_a_scenario_gives_its_moving_source_from_the_first_joint_state(gimbal, tmp_path):
    from antenna_es.core.scenario import load_scenario
    _, want, root = gimbal
    m = _analyze(root / 'plain', tmp_path / 'o', '--scenario', 'leo_pass', '--no-figures')['bags'][0]
    scn = load_scenario('leo_pass')
    assert m['source_from'] == '--scenario leo_pass' and m['scenario_from'] == '--scenario'
    assert m['source_moving'] is True and m['power_unit'] == scn.power.unit
    # scenario time 0 is the first joint state of the bag (the first samples have no power yet)
    t0 = want['t'] + want['t_skip']
    assert want['t_skip'] > 0
    dirs = np.array([scn.source.direction_at(t) for t in t0])
    alpha = alpha_to(want['theta'], dirs)
    assert_allclose([m['pointing_error_final_rad'], m['pointing_error_max_rad']],
                    [alpha[want['last']].mean(), alpha.max()], rtol=1e-9)


def test_a_bag_with_its_own_source_keeps_it_and_says_the_option_was_not_used(tmp_path, capsys):
    """A SIL-style bag records /signal_source/direction: --source does not replace the measurement."""
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.serialization import serialize_message

    from antenna_es.bag import BagWriter
    from antenna_es.bag.reader import BagReader
    data = make_gimbal_data(seed=3)
    bag, with_dir = tmp_path / 'sil', tmp_path / 'with_dir'
    write_gimbal_bag(bag, data)
    with BagReader(bag) as src, BagWriter(with_dir) as dst:
        for topic, info in src.topics.items():
            dst.add_topic(topic, info.msgtype)
        dst.add_topic('/signal_source/direction', 'geometry_msgs/msg/Vector3Stamped')
        msg = Vector3Stamped()
        msg.vector.z = 1.0                           # the zenith
        dst.write('/signal_source/direction', serialize_message(msg), T0)
        for raw in src.messages():
            dst.write(raw.topic, raw.data, raw.log_time, raw.publish_time)
    m = _analyze(with_dir, tmp_path / 'o', '--source', '0.8', '1.2', '--no-figures')['bags'][0]
    assert m['source_from'] == '/signal_source/direction'
    # a source at the zenith: α = θ1 (over the samples with power)
    assert_allclose(m['pointing_error_max_rad'], expected(data)['theta'][:, 0].max(), rtol=1e-9)
    assert m['notes'] == ['--source not used: the source comes from /signal_source/direction']
    assert 'with_dir: --source not used' in capsys.readouterr().out


# --- bad input: one `error:` line naming the option and what is allowed, exit 2 ----------------
@pytest.mark.parametrize('options, expect', [
    (['--source', '0.8'], 'expected 2 arguments (--source TH1 TH2)'),
    (['--source', '0.8', '1.2', '3'], 'unrecognized arguments: 3 (--source takes 2 values: --source TH1 TH2)'),
    (['--source', 'nan', '1.2'], "--source: 'nan' is not finite"),
    (['--source', '0.8', 'inf'], "--source: 'inf' is not finite"),
    (['--source', 'up', '1.2'], "--source: 'up' is not a number"),
    (['--source', '0.8', '1.2', '--scenario', 'leo_pass'], 'conflicts with the source of --scenario leo_pass'),
    (['--source', '0.96', '2.8', '--scenario', 'ku_1m2', '--power-unit', 'paper'], 'contradicts --scenario ku_1m2'),
    (['--peak-dbm', '-60', '--power-unit', 'paper'], '--peak-dbm and --power-unit paper contradict'),
    (['--peak-dbm', '-60', '--scenario', 'paper'], '--peak-dbm is for power in dBm'),
    (['--peak-dbm', 'nan'], "--peak-dbm: 'nan' is not finite"),
    (['--power-unit', 'W'], "invalid choice: 'W' (choose from 'dBm', 'paper')"),
    (['--scenario', 'nope'], "--scenario: scenario 'nope' is unknown; allowed:"),
])
def test_bad_options_one_error_line_exit_2(gimbal, tmp_path, capsys, options, expect):
    _, _, root = gimbal
    out = tmp_path / 'o'
    try:                                 # argparse's errors exit, the analysis' return 2
        rc = cli_main(['analyze', str(root / 'plain'), '--out', str(out), *options])
    except SystemExit as exc:
        rc = exc.code
    err = [line for line in capsys.readouterr().err.splitlines() if line.startswith('error')]
    assert rc == 2 and len(err) == 1, err
    assert err[0].startswith('error: ') and expect in err[0], err[0]
    assert not (out / 'analysis.json').exists()


def test_the_same_static_source_in_both_options_is_no_conflict(gimbal, tmp_path):
    from antenna_es.core.scenario import load_scenario
    _, _, root = gimbal
    theta = load_scenario('ku_1m2').source.theta
    m = _analyze(root / 'plain', tmp_path / 'o', '--scenario', 'ku_1m2', '--source', *map(repr, theta),
                 '--no-figures')['bags'][0]
    assert m['source_from'] == '--scenario ku_1m2' and m['power_unit'] == 'dBm' and m['beamwidth_rad'] > 0


def test_help_shows_the_options_and_examples(capsys):
    with pytest.raises(SystemExit) as exc:
        cli_main(['analyze', '--help'])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    for word in ('--source TH1 TH2', '--scenario NAME', '--power-unit', '--peak-dbm DBM', 'examples:',
                 'a real gimbal'):
        assert word in text, word
