"""Where a lockstep step's wall time goes: per-step time marks of the two ends of a ping-pong.

The lockstep SIL is a strict ping-pong: the plant sends power sample k, the
controller answers with command k, the plant integrates and sends sample k+1.
With each end marking three instants per step on the shared monotonic clock
(``time.perf_counter_ns``, CLOCK_MONOTONIC: one clock for every process on the
machine), a step splits exactly into six consecutive segments:

=================  ================================================
``a_send``         A's publish call (A: the plant, or the ping)
``a_to_b``         from A's publish returning to B taking the message
``b_logic``        B's work between taking the message and publishing
``b_send``         B's publish call
``b_to_a``         from B's publish returning to A taking the answer
``a_logic``        A's work from taking the answer to the next publish
=================  ================================================

The same marks in the round-trip floor (:mod:`antenna_es.bench.lockstep`)
split the floor the same way, so the SIL's step and the floor compare segment
by segment: the sends and deliveries are the middleware's, the logic is the
nodes'.  A node records with :class:`antenna_es.nodes._trace.StepTrace` when
``ANTENNA_ES_STEP_TRACE`` names a directory (:func:`antenna_es.nodes._trace.from_env`);
:func:`load` reads a trace, :func:`breakdown` joins two and :func:`step_rows`
turns a SIL step and a floor round trip into benchmark rows.
"""
from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from antenna_es.bench import Row, row
from antenna_es.nodes._trace import ENV, SEND, SENT, TAKEN

__all__ = ['SEGMENTS', 'STEP_PARTS', 'breakdown', 'load', 'step_rows', 'traced']

#: the six segments of a step, in order (see the module text)
SEGMENTS = ('a_send', 'a_to_b', 'b_logic', 'b_send', 'b_to_a', 'a_logic')


@contextmanager
def traced(folder: Path | None) -> Iterator[Path | None]:
    """Node processes started inside write their step traces to ``folder``: :data:`ENV` is set in
    ``os.environ``, which they inherit (:func:`antenna_es.launch.ros_env`).  None: no change."""
    if folder is None:
        yield None
        return
    before = os.environ.get(ENV)
    os.environ[ENV] = str(folder)
    try:
        yield folder
    finally:
        if before is None:
            os.environ.pop(ENV, None)
        else:
            os.environ[ENV] = before


def load(path: str | Path) -> np.ndarray:
    """A saved trace: ``(steps, 3)`` int64 ns."""
    if not Path(path).is_file():
        raise FileNotFoundError(f'{path}: no step trace (a node writes <dir>/<node>.npy on exit when {ENV} '
                                f'names <dir>)')
    marks = np.load(Path(path))
    if marks.ndim != 2 or marks.shape[1] != 3:
        raise ValueError(f'{path}: not a step trace (shape {marks.shape}, expected (steps, 3))')
    return marks


def breakdown(a: np.ndarray, b: np.ndarray, skip: float = 0.1) -> dict[str, float]:
    """Mean µs of each of :data:`SEGMENTS` and of the whole ``step``, from the traces of A and B.

    Step k of A (its marks SEND k, SENT k, TAKEN k) pairs with B's marks of
    k; ``a_logic`` runs from A's TAKEN k to its SEND k+1.  Only steps with
    every mark (nonzero) are used, and the first ``skip`` of them are dropped
    (start-up).  ``n`` is the count used.  Raises ``ValueError`` if no step
    is complete or the marks are out of order (the two traces are not of
    the same run).
    """
    n = min(len(a), len(b)) - 1
    if n < 1:
        raise ValueError('the traces hold no complete step')
    a0, a1, b0 = a[:n], a[1:n + 1], b[:n]
    ok = (a0 != 0).all(axis=1) & (b0 != 0).all(axis=1) & (a1[:, SEND] != 0)
    idx = np.flatnonzero(ok)
    idx = idx[int(skip * len(idx)):]
    if not len(idx):
        raise ValueError('the traces hold no complete step')
    a0, a1, b0 = a0[idx], a1[idx], b0[idx]
    seg = np.stack([a0[:, SENT] - a0[:, SEND], b0[:, TAKEN] - a0[:, SENT], b0[:, SEND] - b0[:, TAKEN],
                    b0[:, SENT] - b0[:, SEND], a0[:, TAKEN] - b0[:, SENT], a1[:, SEND] - a0[:, TAKEN]], axis=1)
    if (seg < 0).mean() > 0.1:          # (a delivery can end a little before the send call returns)
        raise ValueError(f'{(seg < 0).mean():.1%} of the segments are negative: the traces are not of one '
                         f'ping-pong (or not marked in order)')
    mean = seg.mean(axis=0) / 1e3
    out = {name: float(v) for name, v in zip(SEGMENTS, mean)}
    out['step'] = float(seg.sum(axis=1).mean() / 1e3)
    out['n'] = float(len(idx))
    return out


#: a step's segments in three parts: the middleware's publish calls, its deliveries (publish
#: returned -> taken by the peer) and the two ends' own work
STEP_PARTS = {'publish calls': ('a_send', 'b_send'), 'deliveries': ('a_to_b', 'b_to_a'),
              'node logic': ('a_logic', 'b_logic')}


def step_rows(sil: dict[str, float], floor: dict[str, float]) -> list[Row]:
    """Rows splitting a traced --no-record SIL step and a traced floor round trip, run back to back
    (``sil``, ``floor``: :func:`breakdown`), and what the SIL would reach with its own logic but the
    floor's publish calls and deliveries."""
    label = 'lockstep step split'

    def part(b: dict[str, float], name: str) -> float:
        return sum(b[s] for s in STEP_PARTS[name])
    rows = [row(label, f'{name}, mean µs a step: {" + ".join(f"{sil[s]:.1f}" for s in segs)} '
                f'(SIL; the floor: {" + ".join(f"{floor[s]:.1f}" for s in segs)})',
                part(sil, name), 'us', part(floor, name), 'the same in the floor round trip', 'info', None)
            for name, segs in STEP_PARTS.items()]
    logic = part(sil, 'node logic') - part(floor, 'node logic')
    reach = floor['step'] / (floor['step'] + logic)
    rows.append(row(label, f'traced pair: SIL step {sil["step"]:.1f} µs (plant and controller logic '
                    f'{sil["a_logic"]:.1f} + {sil["b_logic"]:.1f}) against a floor round trip of {floor["step"]:.1f} '
                    f'µs: {floor["step"] / sil["step"]:.0%} of that limit; with the floor\'s publish calls and '
                    f'deliveries the SIL\'s own logic would allow {reach:.0%}', floor['step'] / sil['step'] * 100,
                    '%', reach * 100, 'reachable with the floor\'s middleware time', 'info', None))
    return rows
