"""antenna-es analyze timing: lockstep bags on simulated time, realtime bags on wall time, honest gaps.

The synthetic bags replay a lockstep run's message order (power k, joint state k, command k) on a
wall clock that runs faster than real time and stalls now and then, as the graph does: their wall
times have gaps, their samples none.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from antenna_es.analysis.bag_adapter import load_run
from antenna_es.analysis.metrics import rate_stats
from antenna_es.analysis.report import analyze, format_report, run_metrics

T0 = 1_700_000_000_000_000_000          # wall-clock origin, ns since epoch
RATE = 500.0
N = 2000
JS, PW, CMD = '/joint_states', '/received_power', '/effort_controller/commands'


def write_lockstep_bag(path: Path, mode: str = 'lockstep', drop: dict[str, list[int]] | None = None,
                       node_parameters: bool = True, seed: int = 0) -> None:
    """N samples at RATE in sim time; wall: 0.1-0.4 ms per step, a 30-80 ms stall every ~150 steps,
    recorder lag 0-5 ms; then the controller's zero command on exit 1 s later.  ``drop``: per topic,
    the samples the recording lost."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, Float64MultiArray

    from antenna_es.bag import BagWriter
    drop = {k: set(v) for k, v in (drop or {}).items()}
    rng = np.random.default_rng(seed)
    custom = {'scenario': 'paper', 'mode': mode}
    if node_parameters:
        custom['node_parameters'] = json.dumps({'plant_simulator': {'sample_rate_hz': RATE},
                                                'es_controller': {'rate_hz': RATE}})
    js, pw, cmd = JointState(name=['tilt', 'azimuth']), Float64(), Float64MultiArray()
    with BagWriter(path, custom_data=custom) as bag:
        for topic, msgtype in ((JS, 'sensor_msgs/msg/JointState'), (PW, 'std_msgs/msg/Float64'),
                               (CMD, 'std_msgs/msg/Float64MultiArray')):
            bag.add_topic(topic, msgtype)
        wall = T0

        def put(topic: str, msg, k: int) -> None:
            nonlocal wall
            wall += int(rng.integers(20_000, 130_000))
            if k not in drop.get(topic, ()):
                bag.write(topic, serialize_message(msg), wall + int(rng.integers(0, 5_000_000)), wall)

        for k in range(N):
            if rng.random() < 1 / 150:
                wall += int(rng.integers(30_000_000, 80_000_000))
            ns = int(round(k / RATE * 1e9))
            pw.data = 1.0 + 0.001 * k
            put(PW, pw, k)
            js.header.stamp.sec, js.header.stamp.nanosec = divmod(ns, 1_000_000_000)
            js.position = [0.5 + 1e-4 * k, 0.2]
            put(JS, js, k)
            cmd.data = [0.1, -0.2]
            put(CMD, cmd, k)
        wall += 1_000_000_000
        cmd.data = [0.0, 0.0]
        put(CMD, cmd, N)


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    root = tmp_path_factory.mktemp('timing')
    made = {'clean': {}, 'realtime': {'mode': 'realtime'},
            'lossy': {'drop': {JS: [300], PW: [700], CMD: [1200, 1201]}},
            'no_params': {'node_parameters': False}}
    for name, kwargs in made.items():
        write_lockstep_bag(root / name, **kwargs)
    return {name: root / name for name in made}


def test_lockstep_bag_times_on_sim_time_without_wall_artefacts(bags):
    run = load_run(bags['clean'])
    # the fixture has the wall artefacts the analysis must not report
    wall = rate_stats(run.log_times[CMD][:-1], RATE)
    assert wall['gaps'] > 3 and wall['mean_rate_hz'] > 2 * RATE
    m, _ = run_metrics(run)
    assert m['mode'] == 'lockstep' and m['time_base'] == 'sim'
    for topic in (JS, PW, CMD):
        row = m['topics'][topic]
        assert row['time_base'] == 'sim', topic
        assert_allclose(row['mean_rate_hz'], RATE, rtol=1e-9, err_msg=topic)
        assert row['jitter_std'] < 1e-12 and not row['gaps'] and row['missing_estimate'] == 0, (topic, row)
    assert m['topics'][JS]['time_source'] == 'header stamp'
    assert m['topics'][PW]['time_source'].startswith('sample index')
    cmd = m['topics'][CMD]
    assert cmd['count'] == N + 1 and cmd['final_zero_command'] is True
    assert cmd['before_first_sample'] == 0 and cmd['duplicates'] == 0
    ctrl = m['controller']
    assert ctrl['time_base'] == 'sim' and ctrl['count'] == N and ctrl['final_zero_command'] is True
    assert_allclose([ctrl['mean_rate_hz'], m['controller_rate_hz']], RATE, rtol=1e-9)
    assert ctrl['gaps'] == 0 and ctrl['missing_estimate'] == 0 and ctrl['max_gap'] < 1.01 / RATE
    # latency stays wall time, and the exit command (1 s after the last sample) is not in it
    assert m['latency']['time_base'] == 'wall' and m['latency']['count'] == N and m['latency']['max'] < 0.01


def test_lockstep_losses_are_counted_where_they_are(bags):
    m, _ = run_metrics(load_run(bags['lossy']))
    js, pw, cmd = (m['topics'][t] for t in (JS, PW, CMD))
    assert (js['count'], js['gaps'], js['missing_estimate'], js['expected_samples']) == (N - 1, 1, 1, N)
    assert pw['count'] == N - 1 and pw['missing_estimate'] == 1
    # two commands lost: one hole of two samples in the answered-sample sequence
    assert cmd['count'] == N - 1 and cmd['missing_estimate'] == 2 and cmd['gaps'] == 1
    assert cmd['final_zero_command'] is True
    assert_allclose(cmd['max_gap'], 3 / RATE, rtol=1e-9)
    assert cmd['duplicates'] == 1          # command 700 pairs with power 699: power 700 was lost
    text = format_report({'bags': [m], 'decode': {}})
    assert f'{JS} {N - 1} (1 missing, 1 gaps)' in text and f'{PW} {N - 1} (1 missing)' in text
    assert f'{CMD} {N - 1} ({N - 2} + the zero command on exit, 2 missing, 1 gaps)' in text


def test_lockstep_rate_from_the_scenario_without_node_parameters(bags):
    run = load_run(bags['no_params'])
    assert run.node_parameters == {} and run.scenario is not None
    m, _ = run_metrics(run)
    assert m['time_base'] == 'sim'
    assert_allclose(m['controller']['nominal_rate_hz'], run.scenario.rate_hz)
    # the paper scenario's rate is the bag's: no gaps on sim time
    assert m['topics'][JS]['gaps'] == (0 if run.scenario.rate_hz == RATE else m['topics'][JS]['gaps'])


def test_realtime_bag_keeps_wall_figures_labelled(bags):
    m, _ = run_metrics(load_run(bags['realtime']))
    assert m['mode'] == 'realtime' and m['time_base'] == 'wall'
    js, pw, cmd = (m['topics'][t] for t in (JS, PW, CMD))
    assert all(row['time_base'] == 'wall' for row in m['topics'].values())
    assert js['gaps'] > 3 and js['mean_rate_hz'] > 2 * RATE          # receive times, as recorded
    # late deliveries are no lost messages: missing comes from the stamps and the counts only
    assert js['missing_basis'] == 'header stamp' and js['missing_estimate'] == 0 and pw['missing_estimate'] == 0
    assert cmd['final_zero_command'] is True and cmd['time_source'] == 'publish time (sender)'
    ctrl = m['controller']
    assert ctrl['time_base'] == 'wall' and ctrl['count'] == N and ctrl['max_gap'] < 0.5   # not the 1 s exit pause
    text = format_report({'bags': [m], 'decode': {}})
    assert '(realtime, wall time)' in text and 'wall gaps' in text


def test_cli_prints_the_time_base(bags, tmp_path, capsys):
    from antenna_es.cli import main as cli_main
    assert cli_main(['analyze', str(bags['clean']), str(bags['realtime']), '--out', str(tmp_path / 'o'),
                     '--no-figures']) == 0
    out = capsys.readouterr().out
    header, _, clean, realtime = out.splitlines()[:4]
    assert ' time ' in header
    assert ' sim ' in clean and ' wall ' in realtime
    assert f'clean (lockstep, sim time): {JS} {N}, {PW} {N}, {CMD} {N + 1} ({N} + the zero command on exit)' in out
    doc = json.loads((tmp_path / 'o' / 'analysis.json').read_text())
    assert [b['time_base'] for b in doc['bags']] == ['sim', 'wall']


def test_a_real_lockstep_run_has_no_gaps_on_sim_time(tmp_path):
    """The graph's own bag: every sample answered once, plus the exit command; wall time is faster."""
    from antenna_es.sil import RunConfig, run_sil
    out = tmp_path / 'bag'
    run_sil(RunConfig(duration=2.0, out=out), progress=None)
    res = analyze([out], tmp_path / 'a', figures=False)
    m = res['bags'][0]
    n = int(round(2.0 * m['controller']['nominal_rate_hz']))
    js, pw, cmd = (m['topics'][t] for t in (JS, PW, CMD))
    assert m['time_base'] == 'sim' and (js['count'], pw['count'], cmd['count']) == (n, n, n + 1)
    assert cmd['final_zero_command'] is True
    for row in (js, pw, cmd):
        assert not row['gaps'] and row['missing_estimate'] == 0, row
    assert_allclose(m['controller_rate_hz'], m['controller']['nominal_rate_hz'], rtol=1e-9)
