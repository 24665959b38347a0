"""The graph starter's parts without a graph: final figures, the timing line, process placement and stops."""
from __future__ import annotations

import os
import signal
import sys

import pytest

from antenna_es.launch import FAST_DDS_PROFILE, Graph
from antenna_es.sil.run import PHASES, RunResult, _plant_figures
from antenna_es.sil.summary import format_phases, format_summary

FINAL = {'state': 'finished', 'sim_time': '2.000000', 'samples': 1000, 'real_time_factor': '4.000',
         'commands_received': 1000, 'lockstep_timeouts': 0}


def test_plant_figures_put_wall_time_and_factor_on_one_interval():
    wall, rtf, line = _plant_figures({**FINAL, 'wall_time_s': '0.400'})
    assert wall == pytest.approx(0.4) and rtf == pytest.approx(5.0)        # sim / wall, not the status' 4.0
    assert line == ('finished: 1000 samples, 2.000 s simulated in 0.400 s wall (real-time factor 5.00), '
                    '1000 commands, 0 timeouts')
    wall, rtf, _ = _plant_figures(FINAL)                                     # no wall_time_s: from the factor
    assert wall == pytest.approx(0.5) and rtf == pytest.approx(4.0)
    assert _plant_figures({'state': 'running'}) == (None, None, None)


def test_summary_says_which_interval_and_gives_the_phases():
    phases = {p: 0.5 for p in PHASES} | {'stepping': 0.4, 'stop es_controller': 0.2, 'stop bag_recorder': 0.5}
    res = RunResult(None, __import__('pathlib').Path('/tmp/x'), 2.0, 0.4, 5.0, {}, None, {}, None, FINAL, phases)
    text = format_summary(res)
    assert 'simulated 2 s in 0.4 s wall from the first sample to the last: real-time factor 5.00' in text
    line = format_phases(phases)
    assert line.startswith('timing, s: start 0.50, connect 0.50') and line.endswith('total 3.00')
    assert 'simulate 0.50 (stepping 0.40)' in line and '(es_controller 0.20, bag_recorder 0.50)' in line
    assert line in text


def _sleeper(graph: Graph, name: str):
    return graph.add(name, cmd=[sys.executable, '-c', 'import time; time.sleep(60)'])


def test_stop_together_signals_every_node_at_once_and_reports_each_exit(tmp_path):
    seen = []
    with Graph(log_dir=tmp_path) as graph:
        for name in ('a', 'b', 'c'):
            _sleeper(graph, name)
        graph.start()
        codes = graph.stop_together(['a', 'b', 'missing'], signal.SIGTERM, timeout=20.0, on_exit=seen.append)
        assert codes == {'a': -signal.SIGTERM, 'b': -signal.SIGTERM}
        assert sorted(seen) == ['a', 'b'] and graph.nodes['c'].alive


@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason='needs 2 CPUs to place')
def test_pin_places_every_thread_of_a_running_process(tmp_path):
    cpu = min(os.sched_getaffinity(0))
    code = 'import threading, time; [threading.Thread(target=time.sleep, args=(60,), daemon=True).start() ' \
           'for _ in range(3)]; print("up", flush=True); time.sleep(60)'
    with Graph(log_dir=tmp_path) as graph:
        proc = graph.add('threads', cmd=[sys.executable, '-c', code])
        graph.start()
        from antenna_es.launch import wait_for
        wait_for(lambda: 'up' in proc.output(), 30.0, 'the threads to start', processes=[proc])
        proc.pin({cpu})
        tids = os.listdir(f'/proc/{proc.proc.pid}/task')
        assert len(tids) >= 4 and all(os.sched_getaffinity(int(t)) == {cpu} for t in tids)


def test_fast_dds_profile_goes_to_the_nodes_unless_the_user_has_one(tmp_path, monkeypatch):
    for var in ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE'):
        monkeypatch.delenv(var, raising=False)
    with Graph(log_dir=tmp_path, fast_dds=True) as graph:
        node = graph.add('n', cmd=['true'])
        own = graph.add('recorder', cmd=['true'], dds_profile=False)
        path = node.env['FASTRTPS_DEFAULT_PROFILES_FILE']
        assert open(path).read() == FAST_DDS_PROFILE and 'FASTRTPS_DEFAULT_PROFILES_FILE' not in own.env
    with Graph(log_dir=tmp_path / 'plain') as graph:                # not asked for: Fast DDS defaults
        assert 'FASTRTPS_DEFAULT_PROFILES_FILE' not in graph.add('n', cmd=['true']).env
    monkeypatch.setenv('FASTDDS_DEFAULT_PROFILES_FILE', '/etc/mine.xml')
    with Graph(log_dir=tmp_path / 'user', fast_dds=True) as graph:  # the user's profiles win
        env = graph.add('n', cmd=['true']).env
        assert 'FASTRTPS_DEFAULT_PROFILES_FILE' not in env and env['FASTDDS_DEFAULT_PROFILES_FILE'] == '/etc/mine.xml'


def test_the_law_gate_and_fade_go_to_the_controller_only_when_set():
    from antenna_es.core.scenario import load_scenario
    from antenna_es.sil.params import node_parameters
    for name, want in (('ku_1m2', {'p_min': -97.0, 'fade_time': 1.0}), ('paper', {})):
        scn = load_scenario(name)
        ctl = node_parameters(scn, scn.initial_position, 'lockstep', 1.0)['es_controller']
        assert {k: ctl[k] for k in ('p_min', 'fade_time') if k in ctl} == want
