"""Beacon effects at the source: slow fading and dropouts, as a dB offset over time.

``fading_depth_db``  standard deviation of the slow fading, dB (0: none): a
                     first-order Gauss–Markov (Ornstein–Uhlenbeck) process
                     with correlation time ``fading_corr_time`` s, seeded.
``dropouts``         intervals ``[[t_start, t_end], ...]`` with no signal: the
                     offset is −inf dB and the receiver sees only its noise
                     floor (``PowerParams.floor_dbm``) and noise.

:class:`Beacon` is stepped at the sample times; the same seed and sample
times give the same sequence in the headless loop and in the SIL graph.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from antenna_es.errors import ConfigError

#: a beacon level at or below this (dB) on the wire means "no signal" (a dropout: −inf dB)
DROPOUT_DB = -1000.0


@dataclass(frozen=True)
class BeaconParams:
    fading_depth_db: float = 0.0
    fading_corr_time: float = 10.0
    dropouts: tuple = ()

    def __post_init__(self) -> None:
        if not (np.isfinite(self.fading_depth_db) and self.fading_depth_db >= 0):
            raise ConfigError(f'beacon.fading_depth_db must be >= 0 dB, got {self.fading_depth_db!r}')
        if not (np.isfinite(self.fading_corr_time) and self.fading_corr_time > 0):
            raise ConfigError(f'beacon.fading_corr_time must be > 0 s, got {self.fading_corr_time!r}')
        drop = np.asarray(self.dropouts, dtype=float).reshape(-1, 2) if len(self.dropouts) else np.zeros((0, 2))
        if not np.all(np.isfinite(drop)) or np.any(drop[:, 1] <= drop[:, 0]):
            raise ConfigError(f'beacon.dropouts must be rows [t_start, t_end] with t_end > t_start, '
                              f'got {self.dropouts!r}')
        object.__setattr__(self, 'dropouts', tuple(map(tuple, drop.tolist())))

    @property
    def active(self) -> bool:
        return self.fading_depth_db > 0 or bool(self.dropouts)


class Beacon:
    """Stateful beacon level: ``level_db(t)`` for non-decreasing sample times ``t``."""

    def __init__(self, params: BeaconParams, seed: int = 0) -> None:
        self.params = params
        self._rng = np.random.default_rng([seed, 0xBEAC0])
        self._fade = 0.0
        self._t = None

    def in_dropout(self, t: float) -> bool:
        return any(a <= t < b for a, b in self.params.dropouts)

    def level_db(self, t: float) -> float:
        """Offset of the received power at ``t``, dB (−inf during a dropout)."""
        p = self.params
        if p.fading_depth_db > 0:
            if self._t is None:
                self._fade = p.fading_depth_db * self._rng.standard_normal()
            elif t > self._t:
                a = np.exp(-(t - self._t) / p.fading_corr_time)
                self._fade = a * self._fade + np.sqrt(1 - a * a) * p.fading_depth_db * self._rng.standard_normal()
            self._t = t
        if self.in_dropout(t):
            return -np.inf
        return float(self._fade)
