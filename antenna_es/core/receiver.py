"""The beacon receiver between the detected power and the controller: filter, reporting rate, delay.

Scenario section ``receiver:`` (all defaults: today's ideal receiver, a reading of every sample at once):

``rate_hz``          reports per second (0: one per sample); at most the sample rate.  Report r is
                     taken at the first sample at or after ``r / rate_hz``.
``latency_s``        fixed delay from a report's measurement to its delivery, s.
``jitter_s``         extra delay per report, uniform in ``[0, jitter_s)``, s (seeded).
``time_constant_s``  first-order post-detection low-pass, s (0: none).  Discretised exactly for
                     an input linear between samples (first-order hold), so a ramp is exact.
``drop_probability`` share of reports lost on the way (seeded, independent per report).

Per sample k (``t_k = k / sample_rate``) :meth:`Receiver.sample` takes the detected power (pattern,
beacon, noise floor: :func:`antenna_es.core.power.detect`), filters it and, at a report, reads it
(noise and quantisation: :func:`antenna_es.core.power.read`, with the caller's generator, so the
ideal receiver draws exactly as before).  Deliveries land on the sample grid: a report is seen
at the first sample at or after its delivery time.  The output is the latest delivered report
(by measurement time), held.  Before the first delivery the output is the first reading: the
receiver is taken to have run at the start posture before t = 0 (a constant history).  Timing
(jitter, drops) is the same for every member of a batch.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Callable

import numpy as np

from antenna_es.errors import ConfigError

__all__ = ['ReceiverParams', 'Receiver']

#: tolerance on sample-grid comparisons (a 20 ms latency at 500 Hz is 10 samples, not 11)
_GRID_TOL = 1e-9


@dataclass(frozen=True)
class ReceiverParams:
    rate_hz: float = 0.0
    latency_s: float = 0.0
    jitter_s: float = 0.0
    time_constant_s: float = 0.0
    drop_probability: float = 0.0

    def __post_init__(self) -> None:
        for name in ('rate_hz', 'latency_s', 'jitter_s', 'time_constant_s', 'drop_probability'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
                raise ConfigError(f'receiver.{name} must be a number, got {value!r}')
            if not (math.isfinite(value) and value >= 0):
                raise ConfigError(f'receiver.{name} must be a finite number >= 0, got {value!r}')
            object.__setattr__(self, name, float(value))
        if self.drop_probability >= 1.0:
            raise ConfigError(f'receiver.drop_probability must be in [0, 1), got {self.drop_probability!r}')

    @property
    def ideal(self) -> bool:
        """Every sample read at once, unfiltered: the paper's measurement."""
        return (self.rate_hz == 0 and self.latency_s == 0 and self.jitter_s == 0 and self.time_constant_s == 0
                and self.drop_probability == 0)

    def check_rate(self, sample_rate_hz: float) -> None:
        """ConfigError unless the reporting rate is at most ``sample_rate_hz``."""
        if self.rate_hz > sample_rate_hz * (1 + _GRID_TOL):
            raise ConfigError(f'receiver.rate_hz ({self.rate_hz:g}) must be at most the sample rate '
                              f'({sample_rate_hz:g} Hz; 0 for a report every sample)')

    def report_rate(self, sample_rate_hz: float) -> float:
        """Reports per second at ``sample_rate_hz`` (rate_hz, or the sample rate for 0)."""
        return self.rate_hz if self.rate_hz > 0 else float(sample_rate_hz)

    def mean_delay(self, sample_rate_hz: float) -> float:
        """Mean age of the held output, s: latency + mean jitter + half a report period (the hold)
        + the filter's group delay at low frequency (its time constant)."""
        return (self.latency_s + 0.5 * self.jitter_s + 0.5 / self.report_rate(sample_rate_hz)
                + self.time_constant_s)


class Receiver:
    """Stateful receiver for one trajectory or a batch (``shape``), stepped sample by sample."""

    def __init__(self, params: ReceiverParams, sample_rate_hz: float, seed: int = 0) -> None:
        params.check_rate(sample_rate_hz)
        self.params = params
        self.sample_rate_hz = float(sample_rate_hz)
        ts = 1.0 / self.sample_rate_hz
        tc = params.time_constant_s
        if tc > 0:       # first-order hold: y_k = e y_{k-1} + b0 x_k + b1 x_{k-1}
            e = math.exp(-ts / tc)
            q = tc / ts * (1.0 - e)
            self._filter: tuple[float, float, float] | None = (e, 1.0 - q, q - e)
        else:
            self._filter = None
        self._rng = np.random.default_rng([int(seed), 0x2EC1])
        self._y = None            # filter output at the last sample
        self._x = None            # filter input at the last sample
        self._next_report = 0     # index of the next report
        self._queue: deque = deque()      # (delivery time, measurement time, value), delivery order
        self.value = None         # held output
        self.measured_at: float | None = None   # measurement time of the held output (None: the history)
        self.first_at: float | None = None      # time of the first reading (the history's value)
        self.reports = self.dropped = self.delivered = 0

    def sample(self, k: int, detected, read: Callable) -> bool:
        """Sample k with ``detected`` power (float or array); ``read(y)`` turns a filtered value into a
        reading (noise, quantisation).  True when a new report was delivered at k; the output is
        :attr:`value`."""
        t = k / self.sample_rate_hz
        x = detected
        if self._filter is None:
            y = x
        elif self._y is None:
            y = x                      # constant history: the filter has settled at the first input
        else:
            e, b0, b1 = self._filter
            y = e * self._y + b0 * x + b1 * self._x
        self._x, self._y = x, y
        prm = self.params
        rate = prm.report_rate(self.sample_rate_hz)
        if t + _GRID_TOL >= self._next_report / rate:
            self._next_report = int(math.floor(t * rate + _GRID_TOL)) + 1
            self.reports += 1
            reading = read(y)
            if self.value is None:
                self.value, self.first_at = reading, t    # the history before the first delivery
            delay = prm.latency_s + (prm.jitter_s * self._rng.random() if prm.jitter_s > 0 else 0.0)
            lost = prm.drop_probability > 0 and self._rng.random() < prm.drop_probability
            if lost:
                self.dropped += 1
            else:
                self._insert(t + delay, t, reading)
        new = False
        while self._queue and self._queue[0][0] <= t + _GRID_TOL:
            _, t_meas, reading = self._queue.popleft()
            if self.measured_at is None or t_meas > self.measured_at:   # (a late, older report is stale)
                self.value, self.measured_at = reading, t_meas
                new = True
                self.delivered += 1
        return new

    @property
    def stamp(self) -> float | None:
        """When the held output was measured (the first reading's time for the history)."""
        return self.first_at if self.measured_at is None else self.measured_at

    def _insert(self, t_deliver: float, t_meas: float, reading) -> None:
        q = self._queue
        if not q or q[-1][0] <= t_deliver:
            q.append((t_deliver, t_meas, reading))
            return
        items = sorted([*q, (t_deliver, t_meas, reading)], key=lambda r: r[0])
        q.clear()
        q.extend(items)
