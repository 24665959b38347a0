"""analysis.steptrace: a lockstep step split from the two ends' time marks (synthetic marks here; the
nodes' own traces are checked in test_run)."""
from __future__ import annotations

import numpy as np
import pytest

from antenna_es.analysis.steptrace import SEGMENTS, SEND, SENT, TAKEN, StepTrace, breakdown, load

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
