"""The compiled ES law and dithers (numba): the one implementation :mod:`antenna_es.core.es_law` runs.

Imported on first use, so loading a scenario or its parameters does not load numba.
"""
from __future__ import annotations

import math

import numba

from antenna_es.core.es_law import (
    _DITHER,
    _EPS,
    _FADE_RATE,
    _HOLD,
    _INVALID,
    _K1,
    _K2,
    _LOST,
    _M1,
    _M2,
    _P0,
    _P_MIN,
    _PHASE,
    _SATURATED,
    _SQUARE_GAIN,
    _T_LAST,
)


# Each dither pair is one scalar function of the phase; the law kernel calls it per step and
# es_law.Dither.u maps it over arrays (averaging, analysis), so there is no second copy.  The
# branches of _dither_pair follow es_law.DITHER_INDEX.
@numba.njit(cache=True)
def _sincos(ph):
    return math.cos(ph), math.sin(ph)


@numba.njit(cache=True)
def _sincos2(ph):
    return 2.0 * math.cos(2.0 * ph), 2.0 * math.sin(2.0 * ph)


@numba.njit(cache=True)
def _sign(v):
    return float((v > 0.0) - (v < 0.0))


@numba.njit(cache=True)
def _square(ph):
    return _SQUARE_GAIN * _sign(math.cos(ph)), _SQUARE_GAIN * _sign(math.sin(ph))


@numba.njit(cache=True)
def _dither_pair(kind, ph):
    if kind == 0:
        return _sincos(ph)
    if kind == 1:
        return _sincos2(ph)
    return _square(ph)


@numba.njit(cache=True)
def _dither_many(kind, phases, out):
    for i in range(phases.shape[0]):
        out[0, i], out[1, i] = _dither_pair(kind, phases[i])




@numba.njit(cache=True)
def _advance(s, t):
    """Integrate the phase from the last step's time to ``t`` (none before the first step)."""
    if s[_T_LAST] == s[_T_LAST]:                   # not NaN: there was a step
        s[_PHASE] += (t - s[_T_LAST]) / s[_EPS]
    s[_T_LAST] = t


@numba.njit(cache=True, inline='always')
def _sample(s, i, p, ku1, ku2, fade):
    """The law for one power sample ``p`` (its slots ``i``: held cost, drive gain): ``(τ1, τ2, saturated)``.

    ``fade``: this step's change of the drive gain (used when ``fade_time`` is set).
    """
    h = s[_P0] - p
    lost = s[_P_MIN] > -math.inf and p < s[_P_MIN]
    if lost:                                       # signal-lost gate: hold the last valid h
        h = s[i]
        s[_LOST] += 1.0
    valid = h > 0.0                                # (NaN is not)
    if valid and not lost and s[_P_MIN] > -math.inf:
        s[i] = h
    if lost or not valid:
        s[_INVALID] += 1.0
    scale = (h if valid else 0.0) / s[_EPS]
    if s[_FADE_RATE] > 0.0:                        # below the gate the drive fades out, else in (NaN: held)
        g = s[i + 1]
        if lost:
            g = max(g - fade, 0.0)
        elif p >= s[_P_MIN]:
            g = min(g + fade, 1.0)
        s[i + 1] = g
        scale *= g
    t1 = scale * ku1
    t2 = scale * ku2
    m1, m2 = s[_M1], s[_M2]
    if (m1 < math.inf or m2 < math.inf) and (abs(t1) > m1 or abs(t2) > m2):
        return min(max(t1, -m1), m1), min(max(t2, -m2), m2), True
    return t1, t2, False


@numba.njit(cache=True, inline='always')
def _gains_times_dither(s, t):
    """Advance to ``t``: ``(k1 u1, k2 u2, fade)``, fade = the drive gain's change over the step."""
    dt = t - s[_T_LAST] if s[_T_LAST] == s[_T_LAST] else 0.0
    _advance(s, t)
    u1, u2 = _dither_pair(int(s[_DITHER]), s[_PHASE])
    return s[_K1] * u1, s[_K2] * u2, max(dt, 0.0) * s[_FADE_RATE]


@numba.njit(cache=True)
def _law_step(t, power, tau, s):
    """One law step at time ``t`` for every sample of ``power`` (B,): τ into ``tau`` (2, B)."""
    ku1, ku2, fade = _gains_times_dither(s, t)
    saturated = False
    for b in range(power.shape[0]):
        tau[0, b], tau[1, b], sat = _sample(s, _HOLD + 2 * b, power[b], ku1, ku2, fade)
        saturated = saturated or sat
    if saturated:
        s[_SATURATED] += 1.0


@numba.njit(cache=True)
def _law_one(t, p, s):
    """:func:`_law_step` for one sample: ``(τ1, τ2)``."""
    ku1, ku2, fade = _gains_times_dither(s, t)
    t1, t2, sat = _sample(s, _HOLD, p, ku1, ku2, fade)
    if sat:
        s[_SATURATED] += 1.0
    return t1, t2
