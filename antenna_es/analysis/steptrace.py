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

The same marks in the round-trip floor (``antenna_es.sil_bench``) split the
floor the same way, so the SIL's step and the floor compare segment by
segment: the sends and deliveries are the middleware's, the logic is the
nodes'.  A node records with :class:`StepTrace` (opt-in, the ``step_trace``
parameter of plant_simulator and es_controller), :func:`breakdown` joins two
traces.  numpy only: no rclpy here.
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np

__all__ = ['SEGMENTS', 'SEND', 'SENT', 'StepTrace', 'TAKEN', 'breakdown', 'load']

#: the six segments of a step, in order (see the module text)
SEGMENTS = ('a_send', 'a_to_b', 'b_logic', 'b_send', 'b_to_a', 'a_logic')

#: marks per step of each end: A: send begins, send returned, answer taken; B: message taken, send
#: begins, send returned
TAKEN, SEND, SENT = 0, 1, 2


class StepTrace:
    """Three time marks (ns) per step ``k`` of one end, written to an ``.npy`` file by :meth:`save`.

    ``mark(slot, k)`` stores ``perf_counter_ns()`` at row ``k`` (grown as
    needed; a step never marked stays 0, which :func:`breakdown` skips).
    The slots are :data:`TAKEN`, :data:`SEND` and :data:`SENT`.
    """

    def __init__(self, path: str | Path, capacity: int = 65536) -> None:
        self.path = Path(path)
        self.marks = np.zeros((capacity, 3), dtype=np.int64)

    def mark(self, slot: int, k: int, ns: int | None = None) -> None:
        """Row ``k``, column ``slot``: ``ns``, by default now."""
        if k >= len(self.marks):
            grown = np.zeros((max(2 * len(self.marks), k + 1), 3), dtype=np.int64)
            grown[:len(self.marks)] = self.marks
            self.marks = grown
        if k >= 0:
            self.marks[k, slot] = time.perf_counter_ns() if ns is None else ns

    def send(self, publish, payload, k: int) -> None:
        """``publish(payload)`` between the marks SEND and SENT of step ``k``."""
        self.mark(SEND, k)
        publish(payload)
        self.mark(SENT, k)

    def save(self) -> Path:
        used = np.flatnonzero(self.marks.any(axis=1))
        n = int(used[-1]) + 1 if len(used) else 0
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.path, 'wb') as fh:          # (np.save on a path would append .npy)
            np.save(fh, self.marks[:n])
        return self.path


def load(path: str | Path) -> np.ndarray:
    """A saved trace: ``(steps, 3)`` int64 ns."""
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
