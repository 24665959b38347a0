"""antenna-es analyze: bags made from core.loop.simulate results → metrics, JSON, figures, CSV; bad input."""
from __future__ import annotations

import csv
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from antenna_es.analysis.bag_adapter import load_run
from antenna_es.analysis.metrics import summarize
from antenna_es.analysis.report import FIGURES, run_metrics
from antenna_es.bag.reader import BagReader
from antenna_es.cli import main as cli_main

T0 = 1_700_000_000_000_000_000          # log-time origin, ns since epoch
PNG = b'\x89PNG\r\n\x1a\n'


def write_sim_bag(path: Path, res, b: int, source_dir, custom_data=None, chunk_size=None,
                  send_lag_seed: int | None = None) -> None:
    """One trajectory of a LoopResult as a bag with the default topics, as `antenna-es run` records them.

    Per control sample k: joint state (stamp = t_k), the power measured there, the
    source direction every 50th sample, then the controller's answer τ_k.  Publish
    times equal the log times, unless ``send_lag_seed``: then each message was sent
    10-300 µs before it was received (seeded), as a DDS recorder stores it.
    """
    rng = np.random.default_rng(send_lag_seed) if send_lag_seed is not None else None
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, Float64MultiArray

    from antenna_es.bag import BagWriter
    kwargs = {'chunk_size': chunk_size} if chunk_size else {}
    with BagWriter(path, custom_data=custom_data or {'scenario': 'paper'}, **kwargs) as writer:
        class bag:                                        # BagWriter with the send times, if any
            add_topic = writer.add_topic

            @staticmethod
            def write(topic: str, data: bytes, log: int) -> None:
                lag = 0 if rng is None else int(rng.integers(10_000, 300_000))
                writer.write(topic, data, log, log - lag)

        bag.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
        bag.add_topic('/received_power', 'std_msgs/msg/Float64')
        bag.add_topic('/effort_controller/commands', 'std_msgs/msg/Float64MultiArray')
        bag.add_topic('/signal_source/direction', 'geometry_msgs/msg/Vector3Stamped')
        js, pw, cmd, sd = JointState(name=['tilt', 'azimuth']), Float64(), Float64MultiArray(), Vector3Stamped()
        sd.vector.x, sd.vector.y, sd.vector.z = (float(v) for v in source_dir)
        for k, t in enumerate(res.t):
            ns = int(round(t * 1e9))
            log = T0 + ns
            js.header.stamp.sec, js.header.stamp.nanosec = divmod(ns, 1_000_000_000)
            js.position = res.theta[k, b].tolist()
            js.velocity = res.theta_dot[k, b].tolist()
            bag.write('/joint_states', serialize_message(js), log)
            pw.data = float(res.power[k, b])
            bag.write('/received_power', serialize_message(pw), log + 10_000)
            if k % 50 == 0:
                sd.header.stamp = js.header.stamp
                bag.write('/signal_source/direction', serialize_message(sd), log + 20_000)
            cmd.data = res.tau[k, b].tolist()
            bag.write('/effort_controller/commands', serialize_message(cmd), log + 100_000)


@pytest.fixture(scope='module')
def sim(tmp_path_factory):
    """Two postures, 3 s of the paper scenario, one bag each."""
    from antenna_es.core.loop import simulate
    from antenna_es.core.scenario import load_scenario
    scn = load_scenario('paper')
    res = simulate(scn, np.stack([scn.posture('red'), scn.posture('blue')]), duration=3.0)
    root = tmp_path_factory.mktemp('bags')
    src = scn.source.direction_at(0.0)
    bags = {}
    for b, name in enumerate(('red', 'blue')):
        bags[name] = root / name
        write_sim_bag(bags[name], res, b, src)
    return scn, res, bags


def test_metrics_equal_summarize_on_the_arrays(sim):
    scn, res, bags = sim
    run = load_run(bags['red'])
    assert run.scenario is not None and run.scenario.name == 'paper'
    got, al = run_metrics(run)
    assert_allclose(al.t, res.t, atol=1e-9)
    assert_allclose(al.theta, res.theta[:, 0])
    assert_allclose(al.tau, res.tau[:, 0])
    want = summarize(res.t, res.theta[:, 0], res.source_theta, res.tau[:, 0], res.power[:, 0],
                     unit='paper', name='red')
    for key, value in want.items():
        if value is None or isinstance(value, str):
            assert got[key] == value, key
        else:
            assert_allclose(got[key], value, rtol=1e-9, atol=1e-12, err_msg=key)
    ctrl = got['controller']
    assert ctrl['nominal_rate_hz'] == scn.rate_hz
    assert_allclose(ctrl['mean_rate_hz'], scn.rate_hz, rtol=1e-9)
    assert ctrl['jitter_std'] < 1e-9 and ctrl['gaps'] == 0
    topics = got['topics']
    assert topics['/joint_states']['count'] == res.t.size
    assert topics['/signal_source/direction']['count'] == (res.t.size + 49) // 50
    assert got['source_moving'] is False and got['pointing_loss_final_db'] is None   # paper pattern


def rewrite_with_rosbags(src: Path, dst: Path) -> None:
    """``src`` copied message by message by rosbags' own writer (rosbag2 v9, MCAP), custom_data too.
    rosbags has no send times: it stores each message's log time as its publish time."""
    import yaml
    from rosbags.rosbag2 import Reader, StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    info = yaml.safe_load((src / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    with Reader(src) as reader, Writer(dst, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        for key, value in (info.get('custom_data') or {}).items():
            writer.set_custom_data(key, value)
        conns = {c.id: writer.add_connection(c.topic, c.msgtype, typestore=store) for c in reader.connections}
        for conn, timestamp, raw in reader.messages():
            writer.write(conns[conn.id], timestamp, raw)


def _assert_same(got, want, where='') -> None:
    """The same JSON-ready values (floats to 1e-12)."""
    if isinstance(want, dict):
        assert sorted(got) == sorted(want), where
        for key in want:
            _assert_same(got[key], want[key], f'{where}.{key}')
    elif isinstance(want, list):
        assert len(got) == len(want), where
        for i, (g, w) in enumerate(zip(got, want)):
            _assert_same(g, w, f'{where}[{i}]')
    elif isinstance(want, float):
        assert_allclose(got, want, rtol=1e-12, atol=1e-15, err_msg=where)
    else:
        assert got == want, where


def test_a_bag_rewritten_by_rosbags_analyses_to_the_same_numbers(sim, tmp_path):
    """This project's bag (with the source direction) and its copy by rosbags' writer: the same metrics."""
    _, _, bags = sim
    copy = tmp_path / 'copy' / 'red'
    copy.parent.mkdir()
    rewrite_with_rosbags(bags['red'], copy)
    want, _ = run_metrics(load_run(bags['red']))
    got, _ = run_metrics(load_run(copy))
    assert got['source_from'] == '/signal_source/direction' and got['scenario'] == 'paper'
    want['bag'] = str(copy)
    _assert_same(got, want)


def test_a_rosbags_copy_without_send_times_says_its_times_are_receive_times(tmp_path):
    """The recorder stored send times; rosbags' copy has only the receive times.  Everything but the
    send-time figures is the same, and those say which times they used (the receive times)."""
    from antenna_es.core.loop import simulate
    from antenna_es.core.scenario import load_scenario
    scn = load_scenario('paper')
    res = simulate(scn, scn.posture('red'), duration=1.0)
    orig, copy = tmp_path / 'orig' / 'run', tmp_path / 'copy' / 'run'
    orig.parent.mkdir()
    copy.parent.mkdir()
    write_sim_bag(orig, res, 0, scn.source.direction_at(0.0), send_lag_seed=4)
    rewrite_with_rosbags(orig, copy)
    want, _ = run_metrics(load_run(orig))
    got, _ = run_metrics(load_run(copy))
    send_keys = ('controller', 'controller_rate_hz', 'controller_jitter_s', 'controller_period_p99_error_s',
                 'latency', 'latency_p50_s', 'latency_p99_s', 'topics', 'bag')
    _assert_same({k: v for k, v in got.items() if k not in send_keys},
                 {k: v for k, v in want.items() if k not in send_keys})
    assert want['controller']['time_source'] == 'publish time (sender)'
    assert got['controller']['time_source'] == 'log time (receive)'
    assert got['latency']['time_source'] == 'log time (receive)'
    with BagReader(orig) as bag:
        cmd = bag.read_series('/effort_controller/commands')
    for m, key in ((want, 'publish_time'), (got, 'log_time')):
        period = np.diff(np.sort(cmd[key])) * 1e-9
        assert_allclose(m['controller_jitter_s'], period.std(), rtol=1e-9, atol=1e-12)
    assert want['controller_jitter_s'] > 1e-5 > got['controller_jitter_s']     # the lags, then none


def test_cli_two_bags_overlaid_json_figures_csv(sim, tmp_path, capsys):
    _, res, bags = sim
    out = tmp_path / 'cmp'
    assert cli_main(['analyze', str(bags['red']), str(bags['blue']), '--out', str(out), '--csv']) == 0
    printed = capsys.readouterr().out
    assert 'red' in printed and 'blue' in printed and 'msgs/s' in printed
    doc = json.loads((out / 'analysis.json').read_text())
    assert [b['name'] for b in doc['bags']] == ['red', 'blue']
    assert doc['decode']['messages'] == sum(b['message_count'] for b in doc['bags'])
    # paper units: no loss in dB, so every figure but the loss below the peak
    assert sorted(Path(p).name for p in doc['figures']) == sorted(set(FIGURES) - {'power_loss.png'})
    for name in doc['figures']:
        data = Path(name).read_bytes()
        assert data[:8] == PNG and len(data) > 10_000, name
    with open(out / 'red' / 'joint_states.csv') as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ['t', 'log_time_ns', 'publish_time_ns', 'stamp', 'position_0', 'position_1',
                       'velocity_0', 'velocity_1']           # effort was not recorded: no columns
    assert len(rows) == res.t.size + 1
    assert int(rows[1][1]) == T0
    assert_allclose([float(v) for v in rows[-1][4:6]], res.theta[-1, 0], rtol=1e-15)
    with open(out / 'blue' / 'effort_controller_commands.csv') as fh:
        header = next(csv.reader(fh))
    assert header == ['t', 'log_time_ns', 'publish_time_ns', 'data_0', 'data_1']
    assert sorted(p.name for p in (out / 'red').iterdir()) == [
        'effort_controller_commands.csv', 'joint_states.csv', 'received_power.csv', 'signal_source_direction.csv']
    # the same output again: refused, nothing rewritten
    before = (out / 'analysis.json').stat().st_mtime_ns
    assert cli_main(['analyze', str(bags['red']), '--out', str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('error: ') and 'analysis.json exists' in err[0]
    assert (out / 'analysis.json').stat().st_mtime_ns == before
    assert cli_main(['analyze', str(bags['red']), '--out', str(out), '--force', '--no-figures']) == 0


def test_dbm_pattern_reports_pointing_loss(tmp_path):
    """A gaussian-pattern scenario in custom_data: loss in dB from the stored beamwidth."""
    from antenna_es.core.loop import simulate
    from antenna_es.core.scenario import load_scenario
    overrides = {'power.model': 'gaussian', 'power.beamwidth': 0.5, 'power.peak_dbm': -60.0,
                 'controller.p0': -50.0}
    scn = load_scenario('paper', overrides)
    res = simulate(scn, scn.posture('red'), duration=1.0)
    write_sim_bag(tmp_path / 'g', res, 0, scn.source.direction_at(0.0),
                  custom_data={'scenario': 'paper', 'overrides': json.dumps(overrides)})
    got, _ = run_metrics(load_run(tmp_path / 'g'))
    want = summarize(res.t, res.theta[:, 0], res.source_theta, res.tau[:, 0], res.power[:, 0],
                     unit='dBm', beamwidth=0.5)
    assert got['power_unit'] == 'dBm' and got['beamwidth_rad'] == 0.5
    assert_allclose(got['pointing_loss_final_db'], want['pointing_loss_final_db'], rtol=1e-9)


# --------------------------------------------------------------------------
# bad input: one `error: ...` line naming the path, exit 2, nothing overwritten
# --------------------------------------------------------------------------
def _bad_inputs(root: Path, good: Path) -> dict[str, tuple[Path, str]]:
    cases = {}
    cases['missing'] = (root / 'nope', 'does not exist')
    (root / 'emptydir').mkdir()
    cases['empty dir'] = (root / 'emptydir', 'not a rosbag2 bag')
    (root / 'notabag').mkdir()
    (root / 'notabag' / 'notes.txt').write_text('hello')
    cases['not a bag'] = (root / 'notabag', 'not a rosbag2 bag')
    (root / 'empty.mcap').write_bytes(b'')
    cases['empty file'] = (root / 'empty.mcap', 'empty')
    (root / 'junk.mcap').write_bytes(b'not an mcap file at all' * 10)
    cases['corrupt file'] = (root / 'junk.mcap', 'not an MCAP file')
    trunc = root / 'trunc'
    shutil.copytree(good, trunc)
    mcap = next(trunc.glob('*.mcap'))
    data = mcap.read_bytes()
    mcap.write_bytes(data[:len(data) // 2])
    cases['truncated'] = (trunc, 'antenna-es bag recover')
    from antenna_es.bag import BagWriter
    with BagWriter(root / 'nomsgs') as bag:
        bag.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
    cases['no messages'] = (root / 'nomsgs', 'no messages')
    return cases


def test_bad_input_one_error_line_exit_2(sim, tmp_path, capsys):
    _, _, bags = sim
    for label, (path, expect) in _bad_inputs(tmp_path, bags['red']).items():
        out = tmp_path / f'out_{label.replace(" ", "_")}'
        rc = cli_main(['analyze', str(path), '--out', str(out)])
        captured = capsys.readouterr()
        lines = captured.err.strip().splitlines()
        assert rc == 2, (label, captured.err)
        assert len(lines) == 1 and lines[0].startswith('error: '), (label, captured.err)
        assert str(path.name) in lines[0] and expect in lines[0], (label, lines[0])
        assert not (out / 'analysis.json').exists(), label
    # never write into a bag
    before = sorted(p.name for p in bags['red'].iterdir())
    assert cli_main(['analyze', str(bags['red']), '--out', str(bags['red'] / 'analysis')]) == 2
    assert 'inside bag' in capsys.readouterr().err
    assert sorted(p.name for p in bags['red'].iterdir()) == before


def test_truncated_bag_after_recover_analyzes(tmp_path, capsys):
    """The error says to run `antenna-es bag recover`; after it, the readable part is analysed."""
    from antenna_es.bag.recover import recover
    from antenna_es.core.loop import simulate
    from antenna_es.core.scenario import load_scenario
    scn = load_scenario('paper')
    res = simulate(scn, scn.posture('red'), duration=2.0)
    bag = tmp_path / 'cut'
    write_sim_bag(bag, res, 0, scn.source.direction_at(0.0), chunk_size=32 * 1024)
    mcap = next(bag.glob('*.mcap'))
    data = mcap.read_bytes()
    mcap.write_bytes(data[:int(len(data) * 0.7)])
    assert cli_main(['analyze', str(bag), '--out', str(tmp_path / 'a'), '--no-figures']) == 2
    assert f'antenna-es bag recover {bag}' in capsys.readouterr().err
    recover(bag)
    assert cli_main(['analyze', str(bag), '--out', str(tmp_path / 'b'), '--no-figures']) == 0
    doc = json.loads((tmp_path / 'b' / 'analysis.json').read_text())
    assert 0 < doc['bags'][0]['samples'] < res.t.size


def test_console_script_no_traceback(tmp_path):
    """The installed `antenna-es` prints one line for a bad bag and no traceback."""
    exe = Path(sys.prefix) / 'bin' / 'antenna-es'
    proc = subprocess.run([str(exe), 'analyze', str(tmp_path / 'missing_bag'), '--out', str(tmp_path / 'o')],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [f'error: {tmp_path / "missing_bag"} does not exist']
    assert 'Traceback' not in proc.stderr
