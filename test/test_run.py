"""``antenna-es run`` end to end: real processes, a bag, the summary; bad input fails fast."""
from __future__ import annotations

import json
import subprocess
import sys
import time

import pytest

CLI = [sys.executable, '-m', 'antenna_es.cli']


def _run(args: list[str], timeout: float, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run(CLI + ['run', *args], capture_output=True, text=True, timeout=timeout, cwd=cwd)


def test_run_paper_converges(tmp_path):
    out = tmp_path / 'bags' / 'paper_red'
    res = _run(['--scenario', 'paper', '--posture', 'red', '--duration', '60', '--out', str(out)], timeout=170)
    assert res.returncode == 0, res.stderr[-4000:]
    assert (out / 'metadata.yaml').is_file()
    text = res.stdout
    assert 'real-time factor' in text and 'convergence' in text and 'timing, s: start' in text
    line = next(ln for ln in text.splitlines() if ln.startswith('convergence'))
    assert 'not reached' not in line, text
    conv = float(line.split(':')[-1].strip().split()[0])
    assert conv < 60.0
    final = float(text.split('final error |θ − θd| = ')[1].split()[0])
    assert final <= 0.05
    assert '/joint_states 30000' in text and '/received_power 30000' in text
    progress = [ln for ln in res.stderr.splitlines() if ln.startswith('  t = ')]     # progress on stderr
    assert progress and all(a != b for a, b in zip(progress, progress[1:])), progress   # each line news
    from antenna_es.bag.reader import BagReader
    with BagReader(out) as bag:
        custom = bag.custom_data
    assert custom['scenario'] == 'paper' and custom['mode'] == 'lockstep' and 'scenario_yaml' in custom
    node_params = json.loads(custom['node_parameters'])
    assert node_params['es_controller']['publish_state'] is False   # lockstep default
    # every reader is matched before the first volatile message: controller + recorder on the power,
    # the recorder and scene_markers on the joint states; plant + recorder on the commands (no ~/state)
    assert node_params['plant_simulator']['wait_subscribers'] == [2, 2]
    assert node_params['es_controller']['wait_subscribers'] == [2, 0]
    from antenna_es.sil import LOCKSTEP_BUSY_WAIT  # lockstep: both ends of the pair poll
    assert node_params['es_controller']['busy_wait'] == node_params['plant_simulator']['busy_wait'] \
        == LOCKSTEP_BUSY_WAIT > 0


def test_run_bad_parameter_fails_fast(tmp_path):
    t0 = time.monotonic()
    res = _run(['--duration', '5', '--out', str(tmp_path / 'b'), '-p', 'es_controller.epsilon:=-0.5'], timeout=60)
    assert res.returncode == 2
    assert 'es_controller' in res.stderr and "'epsilon'" in res.stderr and '> 0' in res.stderr
    assert 'Traceback' not in res.stderr
    assert time.monotonic() - t0 < 30


@pytest.mark.parametrize('args, words', [
    (['-p', 'es_controller.k11:=0.3'], ['k11', 'has no parameter']),
    (['-p', 'nobody.k1:=0.3'], ['nobody', 'unknown node']),
    (['--scenario', 'no_such_scenario'], ['no_such_scenario']),
    (['--posture', 'green'], ['green', 'allowed']),
    (['--foxglove', '70000'], ['--foxglove', "'70000' is not a TCP port", '[0, 65535]']),
])
def test_run_bad_input_one_error_line(tmp_path, args, words):
    res = _run(['--duration', '1', '--out', str(tmp_path / 'b'), *args], timeout=60)
    assert res.returncode == 2
    assert all(w in res.stderr for w in words), res.stderr
    assert 'Traceback' not in res.stderr


def test_run_refuses_existing_out(tmp_path):
    out = tmp_path / 'exists'
    out.mkdir()
    res = _run(['--duration', '1', '--out', str(out)], timeout=60)
    assert res.returncode == 2 and 'exists' in res.stderr


def test_run_help_has_examples():
    res = subprocess.run(CLI + ['run', '--help'], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0 and 'examples:' in res.stdout and '--posture' in res.stdout


def test_cpu_layout_rules():
    from antenna_es.errors import ConfigError
    from antenna_es.sil import cpu_layout
    got = cpu_layout('lockstep', 'auto', {2, 3, 5})
    assert got['plant_simulator'] == {2} and got['es_controller'] == {3}     # the polling pair: a CPU each
    assert got['signal_source'] == got['bag_recorder'] == got['scene_markers'] == got['foxglove_server'] == {2, 5}
    two = cpu_layout('lockstep', 'auto', {0, 1})
    assert two['plant_simulator'] == two['signal_source'] == two['bag_recorder'] == {0} and two['es_controller'] == {1}
    assert cpu_layout('lockstep', 'auto', {0}) == {}          # one CPU: nothing to place
    rt = cpu_layout('realtime', 'auto', {0, 1})
    assert rt['es_controller'] == {0} and rt['plant_simulator'] == rt['signal_source'] == rt['bag_recorder'] == {1}
    assert cpu_layout('lockstep', 'off', {0, 1}) == {}
    with pytest.raises(ConfigError, match='allowed: auto, off'):
        cpu_layout('lockstep', 'sometimes', {0, 1})


@pytest.mark.skipif(len(__import__('os').sched_getaffinity(0)) < 2, reason='needs 2 CPUs to pin')
def test_run_pins_the_lockstep_pair_and_records_state_on_request(tmp_path):
    """The processes really carry the layout; lockstep leaves ~/state off unless asked for."""
    import os

    from antenna_es.bag.reader import BagReader
    from antenna_es.sil import RunConfig, cpu_layout, run_sil
    seen = {}

    def on_graph(graph):
        for name, proc in graph.nodes.items():
            seen[name] = os.sched_getaffinity(proc.proc.pid)
    out = tmp_path / 'bag'
    res = run_sil(RunConfig(duration=2.0, out=out, overrides=['es_controller.publish_state:=true']),
                  progress=None, on_graph=on_graph)
    want = cpu_layout('lockstep', 'auto')
    assert seen == {name: want[name] for name in seen} and len(seen) == 5 and 'scene_markers' in seen
    assert res.topic_counts.get('/received_power') == 1000
    assert res.topic_counts.get('/es_controller/state') == 1000
    # the figures come from the plant's last status; the recorder stops after every other node
    from antenna_es.sil import PHASES
    assert res.plant_final['state'] == 'finished' and int(res.plant_final['samples']) == 1000
    assert res.real_time_factor == pytest.approx(2.0 / res.wall_time)
    assert set(PHASES) <= set(res.phases) and all(res.phases[p] >= 0 for p in PHASES)
    stops = {k: v for k, v in res.phases.items() if k.startswith('stop ')}
    assert len(stops) == 5 and max(stops, key=stops.get) == 'stop bag_recorder'
    with BagReader(out) as bag:
        assert bag.custom_data['cpu_pinning'] == __import__('json').dumps({n: sorted(c) for n, c in want.items()})


def test_run_no_record_runs_the_graph_without_a_recorder(tmp_path):
    """--no-record: the three nodes run and stop cleanly, no bag appears, the summary says why."""
    res = _run(['--duration', '2', '--no-record'], timeout=120, cwd=tmp_path)   # a bag would go to ./bags
    assert res.returncode == 0, res.stderr[-3000:]
    assert '--no-record: this run records nothing' in res.stdout + res.stderr
    assert 'real-time factor' in res.stdout
    assert list(tmp_path.iterdir()) == []
    bad = _run(['--duration', '1', '--no-record', '--out', str(tmp_path / 'b')], timeout=60)
    assert bad.returncode == 2 and '--no-record' in bad.stderr and '--out' in bad.stderr
    assert 'Traceback' not in bad.stderr and not (tmp_path / 'b').exists()


def test_step_trace_splits_the_lockstep_steps_of_a_run(tmp_path):
    """ANTENNA_ES_STEP_TRACE on the pair: one row of marks per sample on each side, and the six segments
    of each step add up to the plant's own wall-clock stepping time (its last status's wall_time_s)."""
    from antenna_es.bench.steptrace import SEGMENTS, breakdown, load, traced
    from antenna_es.sil import RunConfig, run_sil
    with traced(tmp_path):
        res = run_sil(RunConfig(duration=2.0, record=False), progress=None)
    plant, ctrl = load(tmp_path / 'plant_simulator.npy'), load(tmp_path / 'es_controller.npy')
    assert len(plant) == 1000 and len(ctrl) == 1000            # samples 0..999 at 500 Hz
    assert (plant != 0).all() and (ctrl != 0).all()
    whole = breakdown(plant, ctrl, skip=0.0)
    assert whole['n'] == 999                                   # the last sample has no next send
    assert all(whole[s] > 0 for s in SEGMENTS), whole
    wall = float(res.plant_final['wall_time_s'])
    stepped = whole['step'] * 1e-6 * whole['n']                # first send to last send
    assert stepped == pytest.approx(wall, rel=0.1, abs=0.01), (stepped, res.plant_final)


def _children(pid: int) -> list[int]:
    """PIDs whose parent is ``pid`` (from /proc)."""
    import glob
    kids = []
    for stat in glob.glob('/proc/[0-9]*/stat'):
        try:
            fields = open(stat).read().rsplit(')', 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            kids.append(int(stat.split('/')[2]))
    return kids


def test_sigterm_stops_the_run_and_its_nodes():
    """``timeout``, systemd and CI stop a run with SIGTERM: the nodes must not outlive it."""
    import os
    import queue
    import signal
    import threading
    proc = subprocess.Popen(CLI + ['run', '--no-record', '--duration', '100000'], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=lambda: [lines.put(ln) for ln in proc.stdout], daemon=True).start()
    nodes: list[int] = []
    try:
        deadline, seen = time.monotonic() + 90, []
        while not any('simulating' in ln for ln in seen):
            assert time.monotonic() < deadline and proc.poll() is None, ''.join(seen)[-3000:]
            try:
                seen.append(lines.get(timeout=1.0))
            except queue.Empty:
                pass
        nodes += _children(proc.pid)
        assert len(nodes) == 3, (nodes, ''.join(seen)[-2000:])           # source, controller, plant
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=60) == 128 + signal.SIGTERM
        deadline = time.monotonic() + 30
        while any(os.path.exists(f'/proc/{pid}') for pid in nodes) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not [pid for pid in nodes if os.path.exists(f'/proc/{pid}')], 'nodes outlived the run'
    finally:
        if proc.poll() is None:
            proc.kill()
        for pid in nodes:                                  # (reparented if the run died first)
            if os.path.exists(f'/proc/{pid}'):
                os.kill(pid, signal.SIGKILL)
