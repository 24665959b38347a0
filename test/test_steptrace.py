"""bench.steptrace and nodes._trace: a lockstep step split from the two ends' time marks (synthetic marks
here; the nodes' own traces are checked in test_run), and tracing switched on by the environment."""
from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from antenna_es.bench.steptrace import SEGMENTS, breakdown, load, traced
from antenna_es.nodes._trace import ENV, SEND, SENT, TAKEN, StepTrace, from_env

# one step's six segments (ns), in SEGMENTS order
DURATIONS = np.array([30_000, 20_000, 7_000, 31_000, 22_000, 9_000])


def _pair(n: int, durations=DURATIONS, jitter=None) -> tuple[np.ndarray, np.ndarray]:
    """Marks of a perfect ping-pong of ``n`` steps: A sends, B takes, B sends, A takes, A sends..."""
    a, b = np.zeros((n, 3), np.int64), np.zeros((n, 3), np.int64)
    t = 1_000_000_000
    for k in range(n):
        d = durations if jitter is None else durations + jitter[k]
        a[k, SEND] = t
        a[k, SENT] = t = t + d[0]
        b[k, TAKEN] = t = t + d[1]
        b[k, SEND] = t = t + d[2]
        b[k, SENT] = t = t + d[3]
        a[k, TAKEN] = t = t + d[4]
        t += d[5]
    return a, b


def test_breakdown_gives_each_segment_and_the_step():
    rng = np.random.default_rng(1)
    jitter = rng.integers(0, 5_000, size=(200, 6))
    a, b = _pair(200, jitter=jitter)
    got = breakdown(a, b, skip=0.0)
    used = slice(0, 199)                          # the last step has no next send: a_logic unknown
    for i, name in enumerate(SEGMENTS):
        assert got[name] == pytest.approx((DURATIONS[i] + jitter[used, i].mean()) / 1e3)
    assert got['step'] == pytest.approx(sum(got[s] for s in SEGMENTS))
    assert got['n'] == 199


def test_breakdown_skips_start_up_and_unmarked_steps():
    jitter = np.zeros((100, 6), np.int64)
    jitter[:10] = DURATIONS * 9                   # a slow start: ten steps at ten times the time
    a, b = _pair(100, jitter=jitter)
    b[50] = 0                                     # a step the controller never marked
    got = breakdown(a, b, skip=0.11)              # 98 complete steps (one unmarked, one with no next send)
    assert got['n'] == 98 - 10                    # int(0.11 * 98) = 10 dropped: the slow ones
    for i, name in enumerate(SEGMENTS):
        assert got[name] == pytest.approx(DURATIONS[i] / 1e3)
    assert breakdown(a, b, skip=0.0)['step'] > 1.5 * got['step']


def test_breakdown_refuses_traces_of_different_runs():
    a, b = _pair(50)
    with pytest.raises(ValueError, match='negative'):
        breakdown(a, b + 10 ** 9, skip=0.0)       # B's marks a second later than A's answers need
    with pytest.raises(ValueError, match='no complete step'):
        breakdown(a, np.zeros_like(b))
    with pytest.raises(ValueError, match='no complete step'):
        breakdown(a[:1], b[:1])


def test_step_trace_grows_saves_and_loads(tmp_path):
    tr = StepTrace(tmp_path / 'sub' / 'plant.npy', capacity=4)
    for k in range(10):
        tr.mark(SEND, k)
        tr.mark(SENT, k)
    tr.mark(TAKEN, 3, 123)
    tr.mark(TAKEN, -1)                            # before the first sample: nowhere
    assert len(tr.marks) >= 10
    path = tr.save()
    assert path == tmp_path / 'sub' / 'plant.npy'
    marks = load(path)
    assert marks.shape == (10, 3)                 # trimmed to the last marked step
    assert marks[3, TAKEN] == 123 and marks[4, TAKEN] == 0
    assert (marks[:, SENT] >= marks[:, SEND]).all() and (np.diff(marks[:, SEND]) > 0).all()
    np.save(tmp_path / 'bad.npy', np.zeros(5))
    with pytest.raises(ValueError, match='not a step trace'):
        load(tmp_path / 'bad.npy')


def test_from_env_is_off_unless_the_variable_names_a_directory(tmp_path, monkeypatch):
    monkeypatch.delenv(ENV, raising=False)
    assert from_env('plant_simulator') is None
    monkeypatch.setenv(ENV, '')
    assert from_env('plant_simulator') is None
    (tmp_path / 'file').write_text('')
    monkeypatch.setenv(ENV, str(tmp_path / 'file'))
    with pytest.raises(ValueError, match=f'{ENV}=.*not a directory'):
        from_env('plant_simulator')
    monkeypatch.setenv(ENV, str(tmp_path / 'traces'))          # created when the trace is saved
    trace = from_env('es_controller')
    assert trace is not None and trace.path == tmp_path / 'traces' / 'es_controller.npy'


def test_a_process_traced_from_the_environment_saves_on_exit(tmp_path):
    """What the lockstep bench relies on: the variable set around a process start (``traced``) reaches the
    process, whose trace is written when it exits without saving it itself; outside ``traced`` it is unset."""
    code = ('from antenna_es.nodes._trace import SEND, from_env\n'
            'trace = from_env("plant_simulator")\n'
            'for k in range(5):\n'
            '    trace.mark(SEND, k, 1000 + k)\n')
    with traced(tmp_path / 'traces') as folder:
        assert os.environ[ENV] == str(folder)
        subprocess.run([sys.executable, '-c', code], env=dict(os.environ), check=True, timeout=60)
    assert ENV not in os.environ
    marks = load(folder / 'plant_simulator.npy')
    assert marks[:, SEND].tolist() == [1000, 1001, 1002, 1003, 1004]
    with pytest.raises(FileNotFoundError, match=f'no step trace.*{ENV}'):
        load(folder / 'es_controller.npy')
