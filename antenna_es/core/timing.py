"""Period statistics of a stream of message or tick times (numpy only)."""
from __future__ import annotations

from typing import Any

import numpy as np

from antenna_es.errors import ConfigError


def rate_stats(times: Any, nominal_rate_hz: float | None = None, gap_factor: float = 1.5) -> dict[str, Any]:
    """Achieved rate and period jitter of message times ``times`` (s).

    ``mean_rate_hz`` ((N−1)/span), ``period_mean``, ``period_mean_error`` and
    ``period_p99_error`` (mean and 99th percentile of ``|period − nominal|``),
    ``jitter_std``, ``max_gap`` (s); ``count``, ``duration``, ``nominal_period``
    (``1/nominal_rate_hz``, else the median period), ``gaps`` (periods over
    ``gap_factor`` nominal ones), ``missing_estimate`` and ``out_of_order``.
    """
    times = np.asarray(times, dtype=float)
    if times.ndim != 1 or times.size < 2:
        raise ConfigError(f'times needs at least 2 messages to measure a rate, got {times.size}')
    out_of_order = int(np.count_nonzero(np.diff(times) < 0))
    ts = np.sort(times)
    period = np.diff(ts)
    span = float(ts[-1] - ts[0])
    if span <= 0:
        raise ConfigError(f'times span zero seconds ({times.size} messages at {ts[0]!r}); no rate')
    nominal = 1.0 / nominal_rate_hz if nominal_rate_hz is not None else float(np.median(period))
    if nominal <= 0:           # more than half the messages share a stamp
        nominal = span / (ts.size - 1)
    long = period > gap_factor * nominal
    error = np.abs(period - nominal)
    return {
        'count': int(ts.size), 'duration': span, 'mean_rate_hz': (ts.size - 1) / span,
        'period_mean': float(period.mean()), 'nominal_period': nominal,
        'period_mean_error': float(error.mean()), 'period_p99_error': float(np.percentile(error, 99)),
        'jitter_std': float(period.std()), 'max_gap': float(period.max()), 'gaps': int(np.count_nonzero(long)),
        'missing_estimate': int(np.sum(np.maximum(np.rint(period[long] / nominal) - 1, 0))),
        'out_of_order': out_of_order,
    }
