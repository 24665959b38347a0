"""Pointing from an ephemeris: a TLE set and a ground site through SGP4 to joint targets.

Chain, per time ``t`` (s of scenario time after ``start_utc``):

1. ``sgp4`` (Vallado's SGP4, the ``sgp4`` package) gives the satellite's position in
   TEME, km.
2. TEME → Earth-fixed (PEF): a rotation by the Greenwich mean sidereal time,
   ``r_pef = R3(GMST) r_teme`` (Vallado, Crawford, Hujsak, Kelso, "Revisiting
   Spacetrack Report #3", AIAA 2006-6753, Appendix C), GMST by IAU-82
   (``sgp4.propagation.gstime``).  Neglected: polar motion (< 0.5″) and UT1 − UTC
   (< 0.9 s, which turns the Earth by < 14″); both are far inside a beamwidth.
3. The site: WGS-84 geodetic latitude, longitude, height → ECEF (NIMA TR8350.2,
   Chapter 4), and the local east-north-up (ENU) axes.
4. Base frame (DESIGN.md: K vertical): REP 103's ENU by default (I east, J north,
   K up); ``Site.i_azimuth_deg`` is the compass azimuth of I when the gimbal's
   azimuth zero points elsewhere (J is then 90° anticlockwise of I seen from above).
   θ1 is the zenith angle (90° − elevation) and θ2 the angle from I towards J, so
   θ2 = ``i_azimuth_deg`` − compass azimuth (in rad).

:meth:`Ephemeris.track` gives the joint target with its rate and acceleration
(central differences over ±``DIFF_STEP`` s of the same chain) and a continuous
azimuth.  :meth:`Ephemeris.aged` models an old TLE: see there.
"""
from __future__ import annotations

import datetime as dt
import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from antenna_es.errors import ConfigError

# WGS-84 (NIMA TR8350.2, table 3.1)
WGS84_A_KM = 6378.137
WGS84_F = 1.0 / 298.257223563
DIFF_STEP = 0.5          # s: central-difference step of the rates and accelerations
_E2 = WGS84_F * (2.0 - WGS84_F)


# --------------------------------------------------------------------------
# TLE files
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class TLE:
    """One two-line element set: ``name`` ('' for a bare 2-line set), both lines, where it came from."""

    name: str
    line1: str
    line2: str
    source: str = ''

    @property
    def catalog_number(self) -> str:
        return self.line1[2:7].strip()

    def satrec(self):
        from sgp4.api import Satrec
        return Satrec.twoline2rv(self.line1, self.line2)

    @property
    def epoch_utc(self) -> dt.datetime:
        from sgp4.conveniences import sat_epoch_datetime
        return sat_epoch_datetime(self.satrec())


def _check_tle_line(where: str, line: str, number: str) -> None:
    from sgp4.io import compute_checksum
    if len(line) < 69 or not line.startswith(f'{number} '):
        raise ConfigError(f'{where}: TLE line {number} must start with "{number} " and have 69 characters, '
                          f'got {len(line)}: {line!r}')
    if not line[68].isdigit() or int(line[68]) != compute_checksum(line):
        raise ConfigError(f'{where}: TLE line {number} checksum is {line[68]!r}, its characters sum to '
                          f'{compute_checksum(line)} (mod 10): a corrupted or hand-edited line')


def parse_tle(text: str, source: str = '<text>') -> list[TLE]:
    """Every TLE set in ``text``: 2-line sets, or 3-line sets with a name line (``0 NAME`` or ``NAME``).

    Blank lines and ``#`` comments are skipped.  A bad set raises :class:`ConfigError` naming
    ``source`` and the line number.
    """
    lines = [(i + 1, raw.rstrip()) for i, raw in enumerate(text.splitlines())]
    lines = [(n, s) for n, s in lines if s.strip() and not s.lstrip().startswith('#')]
    sets: list[TLE] = []
    k = 0
    while k < len(lines):
        n, s = lines[k]
        name = ''
        if not s.startswith('1 '):
            if s.startswith('2 '):
                raise ConfigError(f'{source}:{n}: TLE line 2 without a line 1 before it')
            name = s[2:].strip() if s.startswith('0 ') else s.strip()
            k += 1
            if k >= len(lines):
                raise ConfigError(f'{source}:{n}: name line {s!r} is not followed by a TLE set')
            n, s = lines[k]
            if not s.startswith('1 '):
                raise ConfigError(f'{source}:{n}: expected TLE line 1 (starting "1 ") after the name line, '
                                  f'got {s!r}')
        if k + 1 >= len(lines):
            raise ConfigError(f'{source}:{n}: TLE line 1 is not followed by line 2')
        n2, s2 = lines[k + 1]
        if not s2.startswith('2 '):
            raise ConfigError(f'{source}:{n2}: expected TLE line 2 (starting "2 "), got {s2!r}')
        tle = TLE(name, s, s2, source)
        _check_tle_line(f'{source}:{n}', s, '1')
        _check_tle_line(f'{source}:{n2}', s2, '2')
        if s[2:7] != s2[2:7]:
            raise ConfigError(f'{source}:{n2}: catalog numbers of lines 1 and 2 differ ({s[2:7]!r}, {s2[2:7]!r})')
        _check_format(f'{source}:{n}', tle)
        sets.append(tle)
        k += 2
    if not sets:
        raise ConfigError(f'{source}: holds no TLE set')
    return sets


def _check_format(where: str, tle: TLE) -> None:
    from sgp4.earth_gravity import wgs72
    from sgp4.io import twoline2rv
    try:
        twoline2rv(tle.line1, tle.line2, wgs72)       # sgp4's own column-by-column format check
    except ValueError as exc:
        first = str(exc).strip().splitlines()[0]
        raise ConfigError(f'{where}: not a valid TLE set ({first})') from None


def resolve_path(path: str | Path) -> Path:
    """``path`` as given if it exists, else relative to the config directory (``config/``)."""
    p = Path(path)
    if p.is_absolute() or p.exists():
        return p
    from antenna_es.core.scenario import config_dir
    try:
        cand = config_dir() / p
    except ConfigError:
        return p
    return cand if cand.exists() else p


def load_tle(path: str | Path, satellite: str | None = None) -> TLE:
    """The set of ``satellite`` (name or catalog number; None: the file's only or first set) in ``path``."""
    p = resolve_path(path)
    if not p.is_file():
        raise ConfigError(f'TLE file {path} does not exist (nor under config/)')
    sets = parse_tle(p.read_text(), str(p))
    if satellite is None or str(satellite).strip() == '':
        return sets[0]
    want = str(satellite).strip()
    for tle in sets:
        if tle.name.strip().lower() == want.lower() or tle.catalog_number == want.lstrip('0') or \
                tle.line1[2:7] == want.rjust(5, '0'):
            return tle
    names = ', '.join(f'{t.name or "?"} ({t.catalog_number})' for t in sets)
    raise ConfigError(f'satellite {want!r} is not in TLE file {p}; it holds: {names}')


# --------------------------------------------------------------------------
# site and time
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class Site:
    """A ground site: WGS-84 geodetic latitude and longitude (deg, east +), height (m).

    ``i_azimuth_deg``: compass azimuth (clockwise from north) of the base axis I; 90 = east
    (REP 103 ENU: I east, J north, K up).
    """

    lat_deg: float
    lon_deg: float
    height_m: float = 0.0
    i_azimuth_deg: float = 90.0

    def __post_init__(self) -> None:
        for name in ('lat_deg', 'lon_deg', 'height_m', 'i_azimuth_deg'):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) or not math.isfinite(v):
                raise ConfigError(f'site {name} must be a finite number, got {v!r}')
            object.__setattr__(self, name, float(v))
        if not -90.0 <= self.lat_deg <= 90.0:
            raise ConfigError(f'site latitude must be in [-90, 90] deg, got {self.lat_deg!r}')
        if not -180.0 <= self.lon_deg <= 360.0:
            raise ConfigError(f'site longitude must be in [-180, 360] deg, got {self.lon_deg!r}')
        if not -500.0 <= self.height_m <= 1.0e5:
            raise ConfigError(f'site height must be in [-500, 100000] m, got {self.height_m!r}')

    def ecef_km(self) -> np.ndarray:
        """Earth-fixed position, km (NIMA TR8350.2, Chapter 4)."""
        phi, lam, h = math.radians(self.lat_deg), math.radians(self.lon_deg), self.height_m / 1000.0
        n = WGS84_A_KM / math.sqrt(1.0 - _E2 * math.sin(phi) ** 2)
        return np.array([(n + h) * math.cos(phi) * math.cos(lam), (n + h) * math.cos(phi) * math.sin(lam),
                         (n * (1.0 - _E2) + h) * math.sin(phi)])

    def to_base(self, r_ecef_km) -> np.ndarray:
        """Site → ``r_ecef_km`` (an Earth-fixed point, km) in the base frame (I, J, K), km."""
        return self.base_axes() @ (np.asarray(r_ecef_km, dtype=float) - self.ecef_km())

    def base_axes(self) -> np.ndarray:
        """Rows I, J, K of the base frame in ECEF: ENU turned about the vertical by ``i_azimuth_deg``."""
        phi, lam = math.radians(self.lat_deg), math.radians(self.lon_deg)
        east = np.array([-math.sin(lam), math.cos(lam), 0.0])
        north = np.array([-math.sin(phi) * math.cos(lam), -math.sin(phi) * math.sin(lam), math.cos(phi)])
        up = np.array([math.cos(phi) * math.cos(lam), math.cos(phi) * math.sin(lam), math.sin(phi)])
        a = math.radians(self.i_azimuth_deg)
        i_axis = math.sin(a) * east + math.cos(a) * north
        j_axis = np.cross(up, i_axis)
        return np.stack([i_axis, j_axis, up])


def parse_utc(text) -> dt.datetime:
    """An ISO 8601 UTC time (``2019-12-09T18:00:00Z``; a naive time is taken as UTC)."""
    if isinstance(text, dt.datetime):
        when = text
    else:
        s = str(text).strip()
        try:
            when = dt.datetime.fromisoformat(s[:-1] + '+00:00' if s.endswith(('Z', 'z')) else s)
        except ValueError:
            raise ConfigError(f'start_utc {text!r} is not an ISO 8601 time such as 2019-12-09T18:00:00Z') from None
    if when.tzinfo is None:
        when = when.replace(tzinfo=dt.timezone.utc)
    return when.astimezone(dt.timezone.utc)


def teme_to_ecef(r_teme, jd_ut1: float) -> tuple[float, float, float]:
    """TEME → Earth-fixed (PEF): ``R3(GMST) r`` (Vallado et al. 2006, Appendix C; IAU-82 GMST of
    ``jd_ut1``, ``sgp4.propagation.gstime``)."""
    from sgp4.propagation import gstime
    g = gstime(jd_ut1)
    c, s = math.cos(g), math.sin(g)
    return c * r_teme[0] + s * r_teme[1], -s * r_teme[0] + c * r_teme[1], float(r_teme[2])


def _julian(when: dt.datetime) -> tuple[float, float]:
    from sgp4.api import jday
    return jday(when.year, when.month, when.day, when.hour, when.minute, when.second + when.microsecond * 1e-6)


# --------------------------------------------------------------------------
# the ephemeris
# --------------------------------------------------------------------------
def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True)
class Ephemeris:
    """Where a TLE says the satellite is, seen from ``site``, for scenario time t after ``start_utc``.

    ``along_track_s``: the modelled satellite runs this many seconds *behind* the TLE's
    (position of t − along_track_s, the Earth turned for t): see :meth:`aged`.
    """

    tle: TLE
    site: Site
    start_utc: dt.datetime
    along_track_s: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, 'start_utc', parse_utc(self.start_utc))
        if not math.isfinite(self.along_track_s):
            raise ConfigError(f'along_track_s must be finite, got {self.along_track_s!r}')
        jd, fr = _julian(self.start_utc)
        object.__setattr__(self, '_jd', (jd, fr))
        object.__setattr__(self, '_sat', self.tle.satrec())
        object.__setattr__(self, '_axes_rows', self.site.base_axes().tolist())
        object.__setattr__(self, '_site_ecef', self.site.ecef_km().tolist())
        object.__setattr__(self, '_cache', [None, None])
        object.__setattr__(self, '_last', [None])       # continuous azimuth of track(): last θ2
        err = self._sat.sgp4(jd, fr)[0]
        if err:
            from sgp4.api import SGP4_ERRORS
            raise ConfigError(f'{self.tle.source}: SGP4 fails at start_utc {self.start_utc.isoformat()}: '
                              f'{SGP4_ERRORS.get(err, err)}')

    def aged(self, seconds: float) -> 'Ephemeris':
        """This ephemeris with the satellite ``seconds`` further behind along its track.

        Models an old TLE.  A mis-predicted drag is a mean-motion error, which grows
        linearly into an along-track (timing) error while the radial and cross-track
        errors stay bounded; so an old TLE's error is mostly along track.  A timing error
        is exactly such an error: the same orbit, reached ``seconds`` later; at the ISS's
        7.66 km/s, 1 s is 7.7 km.
        """
        return replace(self, along_track_s=self.along_track_s + float(seconds))

    @property
    def age_days(self) -> float:
        """Days from the TLE's epoch to ``start_utc``."""
        return (self.start_utc - self.tle.epoch_utc).total_seconds() / 86400.0

    def ecef_km(self, t: float) -> tuple[float, float, float]:
        """The satellite's Earth-fixed (PEF) position at time ``t`` (s), km."""
        jd, fr = self._jd
        frac = fr + t / 86400.0
        err, r, _v = self._sat.sgp4(jd, frac - self.along_track_s / 86400.0)
        if err:
            from sgp4.api import SGP4_ERRORS
            raise ConfigError(f'{self.tle.source}: SGP4 fails at t = {t:g} s: {SGP4_ERRORS.get(err, err)}')
        return teme_to_ecef(r, jd + frac)           # the Earth turned for the true t

    def _topocentric_one(self, t: float) -> tuple[float, float, float]:
        """Site → satellite in the base frame at one time, km (plain floats: the per-step path)."""
        x, y, z = self.ecef_km(t)
        site, ax = self._site_ecef, self._axes_rows
        d = (x - site[0], y - site[1], z - site[2])
        return tuple(ax[i][0] * d[0] + ax[i][1] * d[1] + ax[i][2] * d[2] for i in range(3))

    def topocentric_km(self, t) -> np.ndarray:
        """Site → satellite vector in the base frame (I, J, K), km, shape ``t.shape + (3,)``."""
        t = np.asarray(t, dtype=float)
        out = np.array([self._topocentric_one(float(v)) for v in t.ravel()])
        return out.reshape(t.shape + (3,))

    def direction(self, t) -> np.ndarray:
        """Unit vector to the satellite in the base frame, shape ``t.shape + (3,)``."""
        if np.ndim(t) == 0:
            t = float(t)
            if self._cache[0] != t:                  # direction, then angles, of one t: one SGP4 call
                x, y, z = self._topocentric_one(t)
                n = math.sqrt(x * x + y * y + z * z)
                self._cache[:] = [t, np.array([x / n, y / n, z / n])]
            return self._cache[1].copy()
        rho = self.topocentric_km(t)
        return rho / np.linalg.norm(rho, axis=-1, keepdims=True)

    def angles(self, t) -> np.ndarray:
        """(θ1 zenith angle in [0, π], θ2 azimuth in (−π, π]) rad, shape ``(..., 2)``."""
        from antenna_es.core.geometry import direction_to_angles
        return direction_to_angles(self.direction(t))

    def elevation(self, t) -> np.ndarray:
        """Elevation above the site's horizon, rad."""
        return np.pi / 2 - self.angles(t)[..., 0]

    def range_km(self, t) -> np.ndarray:
        return np.linalg.norm(self.topocentric_km(t), axis=-1)

    def track(self, t: float, near: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Joint target ``(θ, θ̇, θ̈)`` at time ``t``: three (2,) arrays, rad, rad/s, rad/s².

        θ2 is continuous: the branch nearest ``near`` (rad) if given, else nearest the θ2
        of the previous call, else in (−π, π].  Rates and accelerations are central
        differences over ±``DIFF_STEP`` s (the track is smooth on that scale outside the
        zenith keyhole).
        """
        h = DIFF_STEP
        from antenna_es.core.geometry import direction_to_angles
        a = direction_to_angles(np.array([self._topocentric_one(float(t) + dt) for dt in (-h, 0.0, h)])).tolist()
        d_minus, d_plus = _wrap(a[1][1] - a[0][1]), _wrap(a[2][1] - a[1][1])
        ref = near if near is not None else self._last[0]
        az = a[1][1] if ref is None else ref + _wrap(a[1][1] - ref)
        self._last[0] = az
        theta = np.array([a[1][0], az])
        rate = np.array([(a[2][0] - a[0][0]) / (2 * h), (d_minus + d_plus) / (2 * h)])
        acc = np.array([(a[2][0] - 2 * a[1][0] + a[0][0]) / h ** 2, (d_plus - d_minus) / h ** 2])
        return theta, rate, acc

    def passes(self, t0: float, t1: float, step: float = 10.0, min_elevation: float = 0.0) -> list[dict]:
        """Passes above ``min_elevation`` (rad) between t0 and t1 (s): rise, peak, set times (s) and
        peak elevation (rad), to ``step`` s (peak refined to 0.1 s)."""
        ts = np.arange(t0, t1 + step, step)
        el = np.concatenate([self.elevation(ts[i:i + 2000]) for i in range(0, len(ts), 2000)])
        up = el > min_elevation
        out = []
        edges = np.flatnonzero(np.diff(up.astype(int)))
        starts = [0] if up[0] else []
        starts += [e + 1 for e in edges if not up[e]]
        for s in starts:
            e = s
            while e + 1 < len(ts) and up[e + 1]:
                e += 1
            k = s + int(np.argmax(el[s:e + 1]))
            fine = np.arange(ts[max(k - 1, 0)], ts[min(k + 1, len(ts) - 1)] + 0.1, 0.1)
            fe = self.elevation(fine)
            out.append({'rise': float(ts[s]), 'set': float(ts[e]), 'peak': float(fine[int(np.argmax(fe))]),
                        'max_elevation': float(fe.max())})
        return out


def ephemeris(tle_file: str | Path, site: Site, start_utc, satellite: str | None = None,
              along_track_s: float = 0.0) -> Ephemeris:
    """:class:`Ephemeris` of ``satellite`` in ``tle_file``."""
    return Ephemeris(load_tle(tle_file, satellite), site, start_utc, along_track_s)
