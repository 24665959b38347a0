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

Fast path (per control step).  The chain above runs only at interpolation nodes
``NODE_STEP_S`` s apart, a block of ``BLOCK_NODES`` intervals (plus ``SPLINE_MARGIN``
nodes each side) at a time in one vectorised call (``Satrec.sgp4_array``); a cubic
spline through the nodes' base-frame positions r gives r, ṙ, r̈ per step from a
polynomial, and θ, θ̇, θ̈ follow exactly from those (no SGP4 call per step).  (SGP4's
own velocity is not used: it differs from its position's derivative by ~1 cm/s.)
Interpolation error (cubic spline, node step h, M4 = max |r⁽⁴⁾|; Hall & Meyer,
J. Approx. Theory 16, 1976):

    |r − s| ≤ 5 h⁴ M4 / 384,   |ṙ − s'| ≤ h³ M4 / 24,   |r̈ − s''| ≤ 3 h² M4 / 8.

For a near-circular orbit M4 ≈ (n + ωE)⁴ a (n the mean motion, ωE the Earth's
rate, a the orbit radius): for the ISS, 1.4e-8 km/s⁴, so at h = 10 s the position
error is below 2 mm, i.e. 5e-9 rad at the ≥ 400 km range of a pass (rates below
2e-9 rad/s, accelerations below 2e-9 rad/s²): far inside any beamwidth.
:meth:`Ephemeris.interpolation_bound` gives these bounds for the TLE at hand and
``test/test_core_ephemeris.py`` checks the interpolant against the direct chain
(:meth:`Ephemeris.exact_topocentric_km`).  GMST is GMST(start) + ġ t (IAU-82's
``gstime`` of each t would round the Julian date to 50 µs, 2 cm of the Earth's turn).

:meth:`Ephemeris.track` gives the joint target with its rate and acceleration and a
continuous azimuth.  :meth:`Ephemeris.aged` models an old TLE: see there.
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
NODE_STEP_S = 10.0       # s: interpolation node spacing (module docstring: the error bound)
BLOCK_NODES = 32         # node intervals per spline block: one vectorised SGP4 call per 320 s of track
SPLINE_MARGIN = 4        # extra nodes each side of a block's spline (its free ends decay ~4x a node)
EARTH_RATE = 7.292115e-5  # rad/s, ωE (for the interpolation bound only)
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
        object.__setattr__(self, '_axes', self.site.base_axes())
        object.__setattr__(self, '_site_ecef', self.site.ecef_km())
        object.__setattr__(self, '_cache', [None, None])
        object.__setattr__(self, '_last', [None])       # continuous azimuth of track(): last θ2
        object.__setattr__(self, '_blocks', {})         # block index → node positions and rates
        from sgp4.propagation import gstime
        # GMST(t) = GMST(start) + ġ t (module docstring): IAU-82's quadratic term changes ġ by < 1e-15
        # rad/s over days
        turn = (gstime(jd + fr + 0.5) - gstime(jd + fr - 0.5)) % (2 * math.pi)   # over one day, less a turn
        object.__setattr__(self, '_gmst', (gstime(jd + fr), (2 * math.pi + turn) / 86400.0))   # rad, rad/s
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

    # -- the direct chain (SGP4 at the given times) ----------------------------------
    def _pef(self, t) -> np.ndarray:
        """Earth-fixed (PEF) positions (km) at times ``t`` (s, 1-D): one vectorised SGP4 call."""
        jd, fr = self._jd
        t = np.asarray(t, dtype=float)
        frac = fr + t / 86400.0
        err, r, _v = self._sat.sgp4_array(np.full_like(frac, jd), frac - self.along_track_s / 86400.0)
        if np.any(err):
            from sgp4.api import SGP4_ERRORS
            i = int(np.flatnonzero(err)[0])
            raise ConfigError(f'{self.tle.source}: SGP4 fails at t = {t[i]:g} s: '
                              f'{SGP4_ERRORS.get(int(err[i]), int(err[i]))}')
        g0, w = self._gmst
        g = g0 + w * t                                              # the Earth turned for the true t
        c, s = np.cos(g), np.sin(g)
        return np.stack([c * r[:, 0] + s * r[:, 1], -s * r[:, 0] + c * r[:, 1], r[:, 2]], axis=-1)

    def ecef_km(self, t: float) -> tuple[float, float, float]:
        """The satellite's Earth-fixed (PEF) position at time ``t`` (s), km (direct SGP4)."""
        return tuple(self._pef(np.array([float(t)]))[0].tolist())

    def exact_topocentric_km(self, t) -> np.ndarray:
        """Site → satellite in the base frame (km) by the direct chain (one SGP4 evaluation per time),
        shape ``t.shape + (3,)``: the interpolation nodes and the interpolant's reference."""
        t = np.asarray(t, dtype=float)
        return ((self._pef(t.ravel()) - self._site_ecef) @ self._axes.T).reshape(t.shape + (3,))

    # -- the interpolant (module docstring) ------------------------------------------
    def _block(self, b: int) -> list:
        """Cubic-spline coefficients on nodes b·N .. (b+1)·N (N = BLOCK_NODES), per interval as nested
        lists ``[interval][power 3..0][axis]`` (plain floats: the per-step path), fitted with
        ``SPLINE_MARGIN`` extra nodes each side so that the not-a-knot ends fall outside the block."""
        blk = self._blocks.get(b)
        if blk is None:
            from scipy.interpolate import CubicSpline
            if len(self._blocks) > 3:
                self._blocks.clear()
            k = np.arange(b * BLOCK_NODES - SPLINE_MARGIN, (b + 1) * BLOCK_NODES + SPLINE_MARGIN + 1)
            spline = CubicSpline(k * NODE_STEP_S, self.exact_topocentric_km(k * NODE_STEP_S), axis=0)
            c = spline.c[:, SPLINE_MARGIN:SPLINE_MARGIN + BLOCK_NODES]         # (4, N, 3)
            blk = self._blocks[b] = np.moveaxis(c, 1, 0).tolist()
        return blk

    def _state(self, t: float) -> tuple[list, list, list]:
        """r, ṙ, r̈ in the base frame at time ``t`` (s): km, km/s, km/s² (three lists of 3 floats)."""
        h = NODE_STEP_S
        k = math.floor(t / h)
        b = k // BLOCK_NODES
        c3, c2, c1, c0 = self._block(b)[k - b * BLOCK_NODES]
        x = t - k * h                                       # from the interval's left node, s
        pos = [((c3[i] * x + c2[i]) * x + c1[i]) * x + c0[i] for i in range(3)]
        vel = [(3.0 * c3[i] * x + 2.0 * c2[i]) * x + c1[i] for i in range(3)]
        acc = [6.0 * c3[i] * x + 2.0 * c2[i] for i in range(3)]
        return pos, vel, acc

    def interpolation_bound(self) -> dict[str, float]:
        """Bounds of the interpolation error (module docstring) with M4 = (n + ωE)⁴ a (1 + e) of the
        TLE's mean motion n, radius a and eccentricity e, and the range to the satellite ≥ its
        perigee height: ``position_km``, ``angle_rad``, ``rate_rad_s``, ``acc_rad_s2``."""
        sat, h = self._sat, NODE_STEP_S
        n = sat.no_kozai / 60.0                                   # rad/s
        a_km = sat.a * sat.radiusearthkm
        m4 = (n + EARTH_RATE) ** 4 * a_km * (1.0 + sat.ecco)
        rng = max(a_km * (1.0 - sat.ecco) - WGS84_A_KM, 100.0)
        pos, vel, acc = 5 * h ** 4 * m4 / 384, h ** 3 * m4 / 24, 3 * h ** 2 * m4 / 8
        return {'node_step_s': h, 'm4_km_s4': m4, 'position_km': pos, 'angle_rad': pos / rng,
                'rate_rad_s': vel / rng, 'acc_rad_s2': acc / rng}

    def topocentric_km(self, t) -> np.ndarray:
        """Site → satellite vector in the base frame (I, J, K), km, shape ``t.shape + (3,)``."""
        t = np.asarray(t, dtype=float)
        return np.array([self._state(v)[0] for v in t.ravel().tolist()]).reshape(t.shape + (3,))

    def direction(self, t) -> np.ndarray:
        """Unit vector to the satellite in the base frame, shape ``t.shape + (3,)``."""
        if np.ndim(t) == 0:
            t = float(t)
            if self._cache[0] != t:                  # direction, then angles, of one t: one evaluation
                x, y, z = self._state(t)[0]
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
        of the previous call, else in (−π, π].  The rates and accelerations are the exact
        derivatives of θ(r) along the interpolant's r, ṙ, r̈ (singular at the zenith).
        """
        r, v, a = self._state(float(t))
        x, y, z = r
        vx, vy, vz = v
        ax, ay, az_ = a
        rho2 = x * x + y * y
        rho = math.sqrt(rho2)
        n2 = rho2 + z * z
        # θ2 = atan2(y, x)
        cross, dot = x * vy - y * vx, x * vx + y * vy
        th2_dot = cross / rho2
        th2_acc = (x * ay - y * ax) / rho2 - 2.0 * cross * dot / (rho2 * rho2)
        # θ1 = atan2(ρ, z)
        rho_dot = dot / rho
        rho_acc = (vx * vx + vy * vy + x * ax + y * ay) / rho - rho_dot * rho_dot / rho
        num = z * rho_dot - rho * vz
        rdot = dot + z * vz
        th1_dot = num / n2
        th1_acc = (z * rho_acc - rho * az_) / n2 - 2.0 * num * rdot / (n2 * n2)
        az = math.atan2(y, x)
        ref = near if near is not None else self._last[0]
        if ref is not None:
            az = ref + _wrap(az - ref)
        self._last[0] = az
        return (np.array([math.atan2(rho, z), az]), np.array([th1_dot, th2_dot]),
                np.array([th1_acc, th2_acc]))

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
