"""Per-step time marks for the lockstep benchmarks: one opt-in hook, off unless asked for.

With the environment variable ``ANTENNA_ES_STEP_TRACE`` naming a directory, a
node that supports it (plant_simulator, es_controller) marks three instants
per sample on the shared monotonic clock (message taken, send begun, send
returned; ``perf_counter_ns``) and writes them to ``<dir>/<node>.npy`` on
exit.  ``antenna_es.bench.steptrace`` splits a step from two such traces.
"""
from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

__all__ = ['ENV', 'SEND', 'SENT', 'StepTrace', 'TAKEN', 'from_env']

ENV = 'ANTENNA_ES_STEP_TRACE'
#: marks per step: the message taken, the send begun, the send returned
TAKEN, SEND, SENT = 0, 1, 2


class StepTrace:
    """Three time marks (ns) per step ``k`` of one end, written to an ``.npy`` file by :meth:`save`.

    A step never marked stays 0 (the analysis skips it); the rows grow as needed.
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


def from_env(node_name: str) -> StepTrace | None:
    """The trace of ``node_name`` when ``ANTENNA_ES_STEP_TRACE`` is set, else None."""
    where = os.environ.get(ENV)
    return StepTrace(Path(where) / f'{node_name}.npy') if where else None
