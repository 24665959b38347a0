"""``antenna-es bench``: the quick run's JSON has the documented shape (not the numbers); bad names fail fast."""
from __future__ import annotations

import json
import math
import re
import subprocess
import sys

import numpy as np
import pytest

from antenna_es import bench

CLI = [sys.executable, '-m', 'antenna_es.cli']
EXPECTED = {'batch', 'recorder', 'analysis', 'lockstep', 'realtime', 'memory'}
ROW_TYPES = {'benchmark': str, 'figure': str, 'value': float, 'unit': str, 'baseline': (float, type(None)),
             'baseline_label': str, 'ratio': (float, type(None)), 'goal': str, 'met': (bool, type(None))}


def _registered() -> set[str]:
    """The benchmarks a run without --only runs (the opt-in ones are left out)."""
    bench.load_plugins()
    return set(bench.default_names())


def test_every_expected_benchmark_is_registered():
    assert EXPECTED <= _registered()


@pytest.mark.parametrize('name', ['realtime_load', 'dask', 'program_track'])
def test_the_long_benchmarks_are_registered_opt_in_only(name):
    """They load the machine for minutes: named with --only, never part of a plain (or --quick) run."""
    assert name in bench.load_plugins() and bench.OPT_IN == {'realtime_load', 'dask', 'program_track'}
    assert name not in bench.default_names()
    assert bench.summary(name).endswith(f'(opt-in: --only {name})')


def test_quick_run_writes_json_of_the_documented_shape(tmp_path):
    res = subprocess.run(CLI + ['bench', '--quick', '--out', str(tmp_path)], capture_output=True, text=True,
                         timeout=240)
    assert res.returncode == 0, res.stderr[-4000:]
    doc = json.loads((tmp_path / 'bench.json').read_text())
    assert set(doc) == {'date', 'quick', 'machine', 'rows', 'host_steal_percent'}
    steal = doc['host_steal_percent']
    assert set(steal) == _registered()
    assert all(v is None or 0.0 <= v <= 100.0 for v in steal.values()), steal
    assert doc['quick'] is True
    assert isinstance(doc['date'], str) and isinstance(doc['machine'], dict)
    assert doc['rows'], 'no rows'
    for r in doc['rows']:
        assert set(ROW_TYPES) <= set(r), r          # a benchmark may add its own keys (analysis: 'bag', ...)
        for key, types in ROW_TYPES.items():
            assert isinstance(r[key], types), f'{key} = {r[key]!r} in {r}'
        assert math.isfinite(r['value']), r
    # a row names its benchmark in words ('bag recorder', 'lockstep SIL, paper, 500 Hz'), not by registry key
    words = {w for r in doc['rows'] for w in re.split(r'[\s,]+', r['benchmark'])}
    missing = _registered() - words
    assert not missing, f'no row from {sorted(missing)}'
    split = [r for r in doc['rows'] if r['benchmark'] == 'lockstep step split']
    assert [r['unit'] for r in split] == ['us', 'us', 'us', '%'], split   # publish calls, deliveries, logic, reach
    assert all(r['baseline'] is not None and r['value'] > 0 for r in split), split
    for name in _registered():                      # each one ran (the progress lines on stderr)
        assert re.search(rf'^  {re.escape(name)}: [\d.]+ s(, host steal [\d.]+ %)?$', res.stderr, re.M), name


@pytest.mark.parametrize('args, words', [
    (['pong', 'echo', '0.001', 'x.npy'], 'not a pong command'),
    (['pong', 'floor', 'fast'], 'BUSY_WAIT'),
    (['ping'], 'not a pong command'),
])
def test_round_trip_pong_bad_arguments_exit_2(args, words):
    res = subprocess.run([sys.executable, '-m', 'antenna_es.bench.lockstep', *args], capture_output=True, text=True,
                         timeout=60)
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 2 and len(lines) == 1 and lines[0].startswith('error:') and words in lines[0], \
        res.stderr


def test_unknown_benchmark_exits_2_with_one_error_line(tmp_path):
    res = subprocess.run(CLI + ['bench', '--only', 'nonexistent', '--out', str(tmp_path)], capture_output=True,
                         text=True, timeout=60)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('error:') and 'nonexistent' in lines[0], res.stderr
    assert not (tmp_path / 'bench.json').exists()


def test_steal_percent_from_proc_stat_readings():
    from antenna_es.bench._proc import cpu_times, steal_percent
    assert steal_percent((10, 1000), (30, 1200)) == pytest.approx(10.0)
    assert steal_percent((10, 1000), (10, 1000)) is None          # no time passed
    assert steal_percent(None, (1, 2)) is None
    now = cpu_times()
    if now is not None:                                           # Linux
        assert 0 <= now[0] <= now[1]
        one = cpu_times({0})                                      # one CPU's line: a share of the total
        assert one is not None and 0 <= one[0] <= one[1] < now[1]
        assert cpu_times({10 ** 6}) is None                       # no such CPU: no reading, not zero


def test_paced_witness_sleeps_spins_and_drops_what_a_stall_overran(monkeypatch):
    """realtime's baseline: ticks on the grid (half a period out), each reached by a sleep that ends
    ``spin`` early and a spin; after an oversleep of 5.5 ms it is back on the grid, no ticks bunched."""
    import time

    from antenna_es.bench.realtime import paced_ticks
    now = [100.0]
    sleeps: list = []

    def clock() -> float:
        now[0] += 1e-6                               # each read takes a microsecond: the spin ends
        return now[0]

    def sleep(d: float) -> None:
        sleeps.append(d)
        now[0] += d + (0.0055 if len(sleeps) == 10 else 0.0)       # the 10th sleep wakes 5.5 ms late
    monkeypatch.setattr(time, 'perf_counter', clock)
    monkeypatch.setattr(time, 'sleep', sleep)
    t = paced_ticks(0.1, spin=0.0003, period=0.002, offset=0.5)
    phase = (t - t[0]) / 0.002
    assert t[0] == pytest.approx(100.0 + 0.003, abs=1e-4)           # 1.5 periods out
    assert np.allclose(phase[:9], np.arange(9), atol=0.01)            # on the grid
    assert phase[9] == pytest.approx(9 + 2.6, abs=0.01)               # the late tick: 5.2 ms late
    assert np.allclose(phase[10:], np.arange(12, 12 + len(t) - 10), atol=0.01)   # 2 slots dropped
    assert len(t) == 50 - 2                                         # 0.1 s of slots
    assert all(d == pytest.approx(0.0017, abs=1e-4) for d in sleeps[1:9])       # period − spin each


def test_help_lists_every_benchmark_with_its_summary():
    res = subprocess.run(CLI + ['bench', '--help'], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    listed = dict(re.findall(r'^  (\w+)\s{2,}(\S.*)$', res.stdout.split('benchmarks (in the order they run):')[1]
                             .split('examples:')[0], re.M))
    assert list(listed) == list(bench.load_plugins())
    assert all(listed[name] == bench.summary(name) != '' for name in listed), listed


def test_process_readings_of_this_process_and_its_child():
    import os

    from antenna_es.bench._proc import children, cmdline, cpu_seconds, node_pid, status_kib
    from antenna_es.launch import wait_for
    mem = status_kib(os.getpid())
    assert 0 < mem['VmRSS'] <= mem['VmHWM']
    before = cpu_seconds(os.getpid())
    assert before is not None

    def spent() -> bool:                                        # burn a little CPU, then look
        sum(i * i for i in range(10 ** 5))
        return cpu_seconds(os.getpid()) > before
    wait_for(spent, 10.0, 'CPU time of our own to show in /proc')
    child = subprocess.Popen([sys.executable, '-c', 'import sys; sys.stdin.read()', 'plant_simulator'],
                             stdin=subprocess.PIPE)
    try:
        assert child.pid in children(os.getpid())
        wait_for(lambda: cmdline(child.pid)[-1:] == ['plant_simulator'], 10.0, 'the child exec\'d')
        assert node_pid(os.getpid(), 'plant_simulator') == child.pid     # followed to the child
        with pytest.raises(RuntimeError, match='signal_source: PID'):
            node_pid(child.pid, 'signal_source')
    finally:
        child.communicate(b'', timeout=30)
    assert cpu_seconds(child.pid) is None and children(child.pid) == []     # gone: no reading


def _diagnostics_bag(path, statuses):
    """A bag with one /diagnostics DiagnosticArray per (hardware_id, message, values) in ``statuses``."""
    serialize = pytest.importorskip('rclpy.serialization').serialize_message
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    from antenna_es.bag.writer import BagWriter
    with BagWriter(path) as bag:
        bag.add_topic('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray')
        for i, (hw, message, values) in enumerate(statuses):
            status = DiagnosticStatus(name=f'antenna_es: {hw}', hardware_id=hw, message=message,
                                      values=[KeyValue(key=k, value=v) for k, v in values.items()])
            t = 1_700_000_000_000_000_000 + i * 10 ** 9
            bag.write('/diagnostics', serialize(DiagnosticArray(status=[status])), t, t)
    return path


FINAL = {'achieved_rate_hz': '499.93', 'period_jitter_mean_s': '2.1e-05', 'period_jitter_p99_s': '0.00087',
         'latency_p50_s': '0.00093', 'latency_p99_s': '0.0019', 'overruns': '3', 'commands_published': '29996'}


def test_realtime_reads_the_controllers_figures_from_its_final_diagnostics(tmp_path):
    from antenna_es.bag.reader import BagReader
    from antenna_es.bench.realtime import FINAL_KEYS, final_status
    periodic = {'achieved_rate_hz': '1.0', 'overruns': '0'}             # a 1 Hz status: not the final one
    path = _diagnostics_bag(tmp_path / 'ok', [
        ('/es_controller', 'running, ES law on', periodic),
        ('/plant_simulator', 'stopped', dict(FINAL, achieved_rate_hz='1.0')),      # another node's
        ('/es_controller', 'stopped after 60.0 s', FINAL),
        ('/signal_source', 'ok', {})])
    with BagReader(path) as bag:
        got = final_status(bag)
    assert set(got) == set(FINAL_KEYS)
    assert got == {k: float(v) for k, v in FINAL.items()}


@pytest.mark.parametrize('statuses, words', [
    ([('/es_controller', 'running', FINAL)], "no status of /es_controller starting with 'stopped'"),
    ([('/es_controller', 'stopped', {k: v for k, v in FINAL.items() if k != 'latency_p99_s'})],
     'lacks latency_p99_s'),
    ([('/es_controller', 'stopped', dict(FINAL, overruns='n/a'))], "overruns = 'n/a', not a number"),
])
def test_realtime_final_status_missing_or_bad_is_one_clear_error(tmp_path, statuses, words):
    from antenna_es.bag.reader import BagReader
    from antenna_es.bench import BenchError
    from antenna_es.bench.realtime import final_status
    with BagReader(_diagnostics_bag(tmp_path / 'bag', statuses)) as bag:
        with pytest.raises(BenchError, match=re.escape(words)):       # one 'error:' line from antenna-es
            final_status(bag)


def test_load_benchmark_rows_say_converged_and_the_late_shares():
    from antenna_es.bench.rtload import _rows
    f = {'busy': 3, 'duration_s': 60.0, 'load_avg_1min': 4.2, 'steal_percent': [0.2, None],
         'final_error_rad': 0.031, 'convergence_time_s': 33.8, 'ticks_late': 0, 'ticks_missed': 3, 'slots': 30000,
         'periods_late': 30, 'periods_skipped': 330, 'schedule_resets': 2, 'periods': 30330,
         'real_time_factor': 1.0, 'scheduling': {'plant_simulator': 'SCHED_FIFO 50'}}
    rows = _rows('3 busy processes', f, (0.0407, 28.5))
    err, conv, ticks, periods = rows
    assert err['met'] and err['baseline'] == 0.0407 and 'load average 4.20' in err['figure'] and '-' in err['figure']
    assert conv['met'] and conv['value'] == 33.8
    assert ticks['met'] and ticks['value'] == 100 * 3 / 30000
    assert not periods['met'] and 'SCHED_FIFO 50' in periods['figure'] and '2 schedule resets' in periods['figure']
    late = _rows('idle', {**f, 'final_error_rad': 0.1, 'convergence_time_s': None}, (0.0407, 28.5))
    assert not late[0]['met'] and not late[1]['met'] and late[1]['value'] == 60.0      # not reached: the duration
    assert all(r['benchmark'] == 'realtime_load, idle' for r in late)
