"""Period statistics of a stream of message or tick times (numpy only, no rclpy).

The one implementation of the achieved rate, period jitter and gap count: the
analysis of bags (``antenna_es.analysis.metrics.rate_stats`` re-exports it with
its own error type) and the nodes' diagnostics call it.  Bad input raises
:class:`TimingError`, a ``ValueError`` whose message names the argument.
"""
from __future__ import annotations

import math
from collections import deque
from itertools import islice
from typing import Any

import numpy as np

from antenna_es.errors import AntennaEsError

__all__ = ['TimingError', 'rate_stats', 'recent', 'sample_time']


class TimingError(AntennaEsError, ValueError):
    """Times or a rate given to :func:`rate_stats` are not usable; the message names the argument."""


def _positive(name: str, value: Any) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise TimingError(f'{name} must be a number, got {value!r}') from None
    if not (math.isfinite(v) and v > 0):
        raise TimingError(f'{name} must be a finite number > 0, got {value!r}')
    return v


def rate_stats(times: Any, nominal_rate_hz: float | None = None, gap_factor: float = 1.5) -> dict[str, Any]:
    """Achieved rate and period jitter of a stream of message times (s).

    Returns ``mean_rate_hz`` ((N−1)/span), ``period_mean``, ``period_p99_error``
    (99th percentile of ``|period − nominal|``), ``period_mean_error`` (its
    mean), ``jitter_std`` (standard deviation of the period), ``max_gap``
    (longest period), all in s except the rate; plus ``count``, ``duration``,
    ``nominal_period`` (``1/nominal_rate_hz`` or, without it, the median
    period), ``gaps`` (periods longer than ``gap_factor`` nominal periods),
    ``missing_estimate`` (samples those gaps lack) and ``out_of_order`` (times
    earlier than their predecessor; the statistics use the sorted times).
    """
    try:
        times = np.asarray(times, dtype=float)
    except (TypeError, ValueError):
        raise TimingError(f'times must be an array of numbers, got {type(times).__name__}') from None
    if times.ndim != 1:
        raise TimingError(f'times must be 1-D, got shape {times.shape}')
    if not np.all(np.isfinite(times)):
        bad = int(np.count_nonzero(~np.isfinite(times)))
        raise TimingError(f'times has {bad} non-finite value(s) (NaN or inf); all values must be finite')
    if times.size < 2:
        raise TimingError(f'times needs at least 2 messages to measure a rate, got {times.size}')
    gap_factor = _positive('gap_factor', gap_factor)
    out_of_order = int(np.count_nonzero(np.diff(times) < 0))
    ts = np.sort(times)
    period = np.diff(ts)
    span = float(ts[-1] - ts[0])
    if span <= 0:
        raise TimingError(f'times span zero seconds ({times.size} messages at {ts[0]!r}); no rate')
    nominal = 1.0 / _positive('nominal_rate_hz', nominal_rate_hz) if nominal_rate_hz is not None \
        else float(np.median(period))
    if nominal <= 0:           # more than half the messages share a stamp
        nominal = span / (ts.size - 1)
    long = period > gap_factor * nominal
    missing = int(np.sum(np.maximum(np.rint(period[long] / nominal) - 1, 0)))
    error = np.abs(period - nominal)
    return {
        'count': int(ts.size),
        'duration': span,
        'mean_rate_hz': (ts.size - 1) / span,
        'period_mean': float(period.mean()),
        'nominal_period': nominal,
        'period_p99_error': float(np.percentile(error, 99)),
        'period_mean_error': float(error.mean()),
        'jitter_std': float(period.std()),
        'max_gap': float(period.max()),
        'gaps': int(np.count_nonzero(long)),
        'missing_estimate': missing,
        'out_of_order': out_of_order,
    }


def sample_time(k: int, rate_hz: float) -> float:
    """Time of control sample ``k``, s (the headless loop, the plant and the controller all use this)."""
    return k / rate_hz


def recent(values: deque, last: int | None) -> np.ndarray:
    """The ``last`` entries of ``values`` (all: None) as an array, oldest first."""
    if last is None or last >= len(values):
        return np.fromiter(values, float, count=len(values))
    return np.fromiter(islice(reversed(values), last), float, count=last)[::-1]
