"""``antenna-es bench --only program_track``: µs per program-track step, direct SGP4 against the interpolant.

Timed in the same run, on the ``leo_tle`` pass (the controller's ephemeris, aged 2 s), at 500 Hz
steps over a minute of the pass:

- after: :meth:`antenna_es.core.ephemeris.Ephemeris.track` as the product runs it (cubic-spline
  blocks on SGP4 nodes 10 s apart, refreshed every 320 s, its refresh included);
- before: the same target by the direct chain, three SGP4 calls per step (t and t ± 0.5 s, with
  central differences: what ``Ephemeris.track`` did before the interpolant), :class:`DirectTrack`;
- both inside :class:`antenna_es.core.program_track.ProgramTrack` and ``ProgramTrackES`` steps (the
  joint servo's computed torque and, for the latter, the ES law on top).
"""
from __future__ import annotations

import math
import time

import numpy as np

from antenna_es.bench import Row, benchmark, row

__all__ = ['DirectTrack', 'bench_program_track']

RATE_HZ = 500.0
DIFF_STEP = 0.5          # s: the central differences of the direct chain


class DirectTrack:
    """``track(t, near)`` of an Ephemeris by three direct SGP4 calls per step (the pre-interpolant path)."""

    def __init__(self, ephemeris) -> None:
        self.eph = ephemeris
        self._last = None

    def _angles(self, t: float) -> tuple[float, float]:
        from antenna_es.core.ephemeris import teme_to_ecef
        eph = self.eph
        jd, fr = eph._jd
        frac = fr + t / 86400.0
        _err, r, _v = eph._sat.sgp4(jd, frac - eph.along_track_s / 86400.0)
        x, y, z = teme_to_ecef(r, jd + frac)
        site, ax = eph._site_ecef, eph._axes
        d = (x - site[0], y - site[1], z - site[2])
        b = [ax[i][0] * d[0] + ax[i][1] * d[1] + ax[i][2] * d[2] for i in range(3)]
        return math.acos(b[2] / math.sqrt(b[0] ** 2 + b[1] ** 2 + b[2] ** 2)), math.atan2(b[1], b[0])

    def track(self, t: float, near: float | None = None):
        h = DIFF_STEP
        a = [self._angles(float(t) + dt) for dt in (-h, 0.0, h)]

        def wrap(v):
            return (v + math.pi) % (2.0 * math.pi) - math.pi
        d_minus, d_plus = wrap(a[1][1] - a[0][1]), wrap(a[2][1] - a[1][1])
        ref = near if near is not None else self._last
        az = a[1][1] if ref is None else ref + wrap(a[1][1] - ref)
        self._last = az
        return (np.array([a[1][0], az]), np.array([(a[2][0] - a[0][0]) / (2 * h), (d_minus + d_plus) / (2 * h)]),
                np.array([(a[2][0] - 2 * a[1][0] + a[0][0]) / h ** 2, (d_plus - d_minus) / h ** 2]))


def _per_step_us(fn, n: int, t0: float) -> float:
    """Best of three runs of ``n`` steps from ``t0`` at RATE_HZ, µs per step."""
    best = math.inf
    for rep in range(3):
        start = t0 + rep * n / RATE_HZ
        tic = time.perf_counter()
        for k in range(n):
            fn(start + k / RATE_HZ)
        best = min(best, (time.perf_counter() - tic) / n * 1e6)
    return best


@benchmark('program_track', opt_in=True)
def bench_program_track(quick: bool) -> list[Row]:
    """Program-track step (ephemeris, + servo, + ES), µs: direct SGP4 (3 calls) vs the interpolant."""
    from antenna_es.core.program_track import controller_ephemeris, make_program_controller
    from antenna_es.studies import leo_tle_scenario
    scn = leo_tle_scenario()
    n = 2000 if quick else 10000
    theta = np.asarray(scn.initial_position, dtype=float)
    rows: list[Row] = []
    eph_fast, eph_direct = controller_ephemeris(scn), DirectTrack(controller_ephemeris(scn))
    after = _per_step_us(eph_fast.track, n, 30.0)
    before = _per_step_us(eph_direct.track, n, 30.0)
    rows.append(row('program_track', 'Ephemeris.track per step, µs (baseline: direct SGP4)', after, 'us', before,
                    'direct SGP4, 3 calls/step', '<= 50 us (2.5 % of 2 ms)', after <= 50.0))
    power, zero = float(scn.power.peak_dbm), np.zeros(2)
    for name in ('program', 'program_es'):
        fast, direct = make_program_controller(name, scn), make_program_controller(name, scn)
        direct.ephemeris = DirectTrack(direct.ephemeris)
        after = _per_step_us(lambda t, c=fast: c.step(t, power, theta, zero), n, 30.0)
        before = _per_step_us(lambda t, c=direct: c.step(t, power, theta, zero), n, 30.0)
        label = 'ProgramTrack' if name == 'program' else 'ProgramTrackES'
        rows.append(row('program_track', f'{label}.step, µs (baseline: direct SGP4)', after, 'us', before,
                        'direct SGP4, 3 calls/step', '< 1000 us (half of 2 ms)', after < 1000.0))
    return rows
