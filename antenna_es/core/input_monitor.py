"""The power stream as the controller hears it: report rate, inter-arrival jitter and sample age.

:class:`InputMonitor` keeps the arrival times of new reports on the controller's clock and, where
the input carries a stamp (its measurement time on the same clock), their ages.  Its statistics
feed the controller's diagnostics, which compare them with what the law needs
(:func:`assess_input`, from the delayed averaged system of :mod:`antenna_es.core.latency`).
"""
from __future__ import annotations

import math
from collections import deque

import numpy as np

from antenna_es.core.es_law import DITHERS
from antenna_es.core.timing import recent

__all__ = ['InputMonitor', 'assess_input', 'dither_period']

#: fewer reports than this per dither period: the law's correlation of dither and cost degrades
FEW_SAMPLES = 6.0
#: at or below this many reports per dither period they alias it (core.latency: the loop is lost)
ALIASED = 2.24
#: a delay beyond this share of the predicted limit is worth a warning
NEAR = 0.7


class InputMonitor:
    """Arrivals of new reports (``arrived``) and their statistics over the last ``last`` of them."""

    def __init__(self, history: int = 30000) -> None:
        self.arrivals: deque[float] = deque(maxlen=history)
        self.ages: deque[float] = deque(maxlen=history)
        self.reports = 0
        self._stamp: float | None = None

    def arrived(self, t: float, stamp: float | None = None) -> bool:
        """A message at ``t`` (stamped ``stamp``, or None); False when its stamp repeats the last one
        (a held report sent again: not a new sample)."""
        if stamp is not None:
            if stamp == self._stamp:
                return False
            self._stamp = stamp
        self.reports += 1
        if self.reports > 1:         # the stream's first message starts the clock (a start-up history)
            self.arrivals.append(t)
            if stamp is not None:
                self.ages.append(t - stamp)
        return True

    def stats(self, last: int | None = None) -> dict[str, float] | None:
        """``rate_hz`` (reports per second), ``interval_p99_s`` and ``jitter_s`` (standard deviation of
        the inter-arrival time) and, with stamps, ``age_p50_s`` / ``age_p99_s``; None below 3 reports."""
        t = recent(self.arrivals, last)
        if t.size < 3 or t[-1] <= t[0]:
            return None
        dt = np.diff(t)
        out = {'rate_hz': float((t.size - 1) / (t[-1] - t[0])), 'jitter_s': float(np.std(dt)),
               'interval_p99_s': float(np.percentile(dt, 99))}
        if self.ages:
            ages = recent(self.ages, last)
            out.update(age_p50_s=float(np.percentile(ages, 50)), age_p99_s=float(np.percentile(ages, 99)))
        return out


def dither_period(es) -> float:
    """The dither's period in time for the law ``es`` (ESParams), s: 2πε (πε for sincos2)."""
    return DITHERS[es.dither].period * es.epsilon


def assess_input(es, stats: dict[str, float], control_rate_hz: float,
                 max_delay_over_epsilon: float = math.inf) -> list[tuple[int, str]]:
    """``(level, reason)`` for what the measured input means for the law ``es`` (ESParams), from the
    delayed averaged system of :mod:`antenna_es.core.latency`:

    - ERROR (2) at ≤ ALIASED reports per dither period (they alias the dither: no averaged drive),
      WARN (1) below FEW_SAMPLES;
    - the chain's delay d ≈ sample age (stamped input) + half the report interval (the hold and the
      law's own torque hold): ERROR when d/ε ≥ ``max_delay_over_epsilon`` (the predicted limit
      δc: the loop is predicted unstable), WARN within NEAR of it.
    """
    period = dither_period(es)
    rate = stats['rate_hz']
    n = rate * period
    out = []
    where = f'input {rate:.1f} Hz, dither period {period * 1e3:.1f} ms at epsilon {es.epsilon:g} s'
    if n <= ALIASED:
        out.append((2, f'{n:.2f} power reports per dither period ({where}): at {ALIASED:g} or fewer they alias the '
                       f'dither, predicted unstable; raise epsilon or the receiver rate'))
    elif n < FEW_SAMPLES:
        out.append((1, f'{n:.1f} power reports per dither period ({where}): fewer than {FEW_SAMPLES:g}; raise '
                       f'epsilon or the receiver rate'))
    if math.isfinite(max_delay_over_epsilon):
        delay = stats.get('age_p50_s', 0.0) + 0.5 / rate
        lag = delay / es.epsilon
        text = (f'measured delay {delay * 1e3:.1f} ms (sample age {stats.get("age_p50_s", 0.0) * 1e3:.1f} ms + half '
                f'the {1e3 / rate:.1f} ms report interval) is {lag:.2f} epsilon')
        if lag >= max_delay_over_epsilon:
            out.append((2, f'{text}, at or beyond the predicted limit {max_delay_over_epsilon:g} epsilon '
                           f'(max_delay_over_epsilon): predicted unstable; epsilon must exceed '
                           f'{delay / max_delay_over_epsilon:.4g} s'))
        elif lag >= NEAR * max_delay_over_epsilon:
            out.append((1, f'{text}, within {1 - NEAR:.0%} of the predicted limit {max_delay_over_epsilon:g} epsilon '
                           f'(max_delay_over_epsilon); raise epsilon for margin'))
    return out
