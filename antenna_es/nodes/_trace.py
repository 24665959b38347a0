"""Opt-in per-step time marks of the lockstep pair, for the benchmarks' step split.

Set :data:`ENV` (``ANTENNA_ES_STEP_TRACE``) to a directory and each traced node
writes ``<dir>/<node_name>.npy`` on exit: three marks per step (:data:`TAKEN`,
:data:`SEND`, :data:`SENT`, ``time.perf_counter_ns``).  Unset or empty: no trace
and no cost beyond one ``is None`` test a step.  ``antenna_es.bench.steptrace``
joins two traces into a step's segments.  numpy only.
"""
from __future__ import annotations

import atexit
import os
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

__all__ = ['ENV', 'SEND', 'SENT', 'StepTrace', 'TAKEN', 'from_env']

#: The environment variable that turns tracing on: the directory the traces go to.
ENV = 'ANTENNA_ES_STEP_TRACE'

#: marks per step of each end: A: send begins, send returned, answer taken; B: message taken, send
#: begins, send returned
TAKEN, SEND, SENT = 0, 1, 2


class StepTrace:
    """Three time marks (ns) per step ``k`` of one end, written to an ``.npy`` file by :meth:`save`.

    ``mark(slot, k)`` stores ``perf_counter_ns()`` at row ``k`` (grown as
    needed; a step never marked stays 0, which the breakdown skips).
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

    def send(self, publish: Callable[[Any], Any], payload: Any, k: int) -> None:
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


def from_env(node_name: str) -> StepTrace | None:
    """The trace of ``node_name`` if :data:`ENV` names a directory, else None.

    The trace writes ``<dir>/<node_name>.npy`` and is saved when the process
    exits (a node that saves it itself earlier only writes it twice).  Raises
    ``ValueError`` naming the variable if it names something that is not a
    directory.
    """
    value = os.environ.get(ENV, '')
    if not value:
        return None
    folder = Path(value)
    if folder.exists() and not folder.is_dir():
        raise ValueError(f'{ENV}={value!r} is not a directory; set it to the directory the step traces '
                         f'go to, or leave it unset')
    trace = StepTrace(folder / f'{node_name}.npy')
    atexit.register(trace.save)
    return trace
