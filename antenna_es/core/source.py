"""Signal-source motion: where the source is, as a unit vector in the base frame.

Motions (``SourceParams.motion``):

``static``     fixed at ``theta`` (θ1 zenith, θ2 azimuth, rad) or ``direction``.
``drift``      ``theta + drift_rate · t`` (rad/s on each axis).
``step``       ``theta`` plus the cumulative offsets of ``steps``
               (``[[t, dθ1, dθ2], ...]``) from their times on: a step depoint.
``leo_pass``   a great-circle arc across the sky: highest elevation
               ``peak_elevation`` (rad) at azimuth ``pass_azimuth`` (rad) at time
               ``pass_peak_time``; horizon to horizon in ``pass_duration`` s at a
               uniform angular rate π / pass_duration.  A high pass comes near
               the zenith, where the azimuth rate of the track, ω / sin z_min at
               closest approach, becomes large (the az-el keyhole).
``waypoints``  ``[[t, θ1, θ2], ...]`` (inline, or a YAML/CSV file in
               ``waypoints_file``), great-circle (slerp) interpolation between
               the waypoints' directions, held before the first and after the last.
``tle``        a satellite on its orbit: the set ``satellite`` (name or catalog
               number; none: the first) of the TLE file ``tle_file`` (as given, or
               under config/) through SGP4, seen from ``site`` = (latitude deg,
               longitude deg east, height m; WGS-84) with t = 0 at ``start_utc``
               (ISO 8601 UTC); ``i_azimuth_deg`` is the compass azimuth of the base
               axis I (90: REP 103's ENU).  See :mod:`antenna_es.core.ephemeris`.

θ1 of the source is its zenith angle, θ2 its azimuth, so a source at
(θ1, θ2) is on the boresight of an antenna at joint angles (θ1, θ2).
"""
from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from antenna_es.core.geometry import angles_to_direction, direction_to_angles
from antenna_es.errors import ConfigError

MOTIONS = ('static', 'drift', 'step', 'leo_pass', 'waypoints', 'tle')


def _finite_vector(name: str, value, size: int) -> tuple[float, ...]:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (size,) or not np.all(np.isfinite(arr)):
        raise ConfigError(f'source.{name} must be {size} finite numbers, got {value!r}')
    return tuple(float(v) for v in arr)


def load_waypoints(path: str | Path) -> np.ndarray:
    """Waypoints ``(N, 3)`` of ``t, θ1, θ2`` from a YAML list or a CSV file (header optional)."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f'source.waypoints_file {path} does not exist')
    if path.suffix.lower() == '.csv':
        rows = []
        with path.open(newline='') as fh:
            for i, rec in enumerate(csv.reader(fh)):
                if not rec or rec[0].strip().startswith('#'):
                    continue
                try:
                    rows.append([float(v) for v in rec[:3]])
                except ValueError:
                    if i == 0:
                        continue          # header line
                    raise ConfigError(f'{path}:{i + 1}: expected three numbers t, theta1, theta2') from None
        data = rows
    else:
        import yaml
        data = yaml.safe_load(path.read_text())
        if isinstance(data, dict):
            data = data.get('waypoints')
    return _check_waypoints(data, str(path))


def _check_waypoints(data, where: str) -> np.ndarray:
    try:
        arr = np.asarray(data, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f'{where}: waypoints must be rows of three numbers [t, theta1, theta2]') from None
    if arr.ndim != 2 or arr.shape[1] != 3 or len(arr) < 1 or not np.all(np.isfinite(arr)):
        raise ConfigError(f'{where}: waypoints must be rows of three finite numbers [t, theta1, theta2]')
    if np.any(np.diff(arr[:, 0]) <= 0):
        raise ConfigError(f'{where}: waypoint times must increase strictly')
    return arr


@dataclass(frozen=True)
class SourceParams:
    """Where the source is over time (see the module docstring)."""

    motion: str = 'static'
    theta: tuple[float, float] | None = (np.pi / 4, np.pi / 2)
    direction: tuple[float, float, float] | None = None
    drift_rate: tuple[float, float] = (0.0, 0.0)
    steps: tuple = ()
    peak_elevation: float = np.deg2rad(80.0)
    pass_azimuth: float = 0.0
    pass_duration: float = 600.0
    pass_peak_time: float | None = None      # default: pass_duration / 2
    waypoints: tuple = ()
    waypoints_file: str | None = None
    tle_file: str | None = None
    satellite: str | None = None
    site: tuple[float, float, float] | None = None     # latitude deg, longitude deg (east +), height m
    start_utc: str | None = None
    i_azimuth_deg: float = 90.0
    _table: np.ndarray | None = field(default=None, compare=False, repr=False)
    _ephemeris: object = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        if self.motion not in MOTIONS:
            raise ConfigError(f'source motion {self.motion!r} is unknown; allowed: {", ".join(MOTIONS)}')
        if self.direction is not None:
            d = _finite_vector('direction', self.direction, 3)
            if np.linalg.norm(d) < 1e-12:
                raise ConfigError('source.direction must not be the zero vector')
            object.__setattr__(self, 'direction', d)
            object.__setattr__(self, 'theta', tuple(direction_to_angles(np.asarray(d)).tolist()))
        elif self.theta is not None:
            object.__setattr__(self, 'theta', _finite_vector('theta', self.theta, 2))
        elif self.motion in ('static', 'drift', 'step'):
            raise ConfigError('source needs theta (θ1, θ2) or direction (x, y, z)')
        object.__setattr__(self, 'drift_rate', _finite_vector('drift_rate', self.drift_rate, 2))
        steps = np.asarray(self.steps, dtype=float).reshape(-1, 3) if len(self.steps) else np.zeros((0, 3))
        if not np.all(np.isfinite(steps)):
            raise ConfigError(f'source.steps must be rows [t, dθ1, dθ2] of finite numbers, got {self.steps!r}')
        object.__setattr__(self, 'steps', tuple(map(tuple, steps.tolist())))
        if self.motion == 'leo_pass':
            if not (0.0 < self.peak_elevation <= np.pi / 2):
                raise ConfigError(f'source.peak_elevation must be in (0, π/2] rad, got {self.peak_elevation!r}')
            if not (np.isfinite(self.pass_duration) and self.pass_duration > 0):
                raise ConfigError(f'source.pass_duration must be > 0 s, got {self.pass_duration!r}')
            if not np.isfinite(self.pass_azimuth):
                raise ConfigError('source.pass_azimuth must be finite')
        if self.motion == 'waypoints':
            table = (load_waypoints(self.waypoints_file) if self.waypoints_file
                     else _check_waypoints(self.waypoints, 'source.waypoints'))
            object.__setattr__(self, '_table', table)
        if self.motion == 'tle':
            object.__setattr__(self, '_ephemeris', self._build_ephemeris())

    def _build_ephemeris(self):
        from antenna_es.core.ephemeris import Ephemeris, Site, load_tle, parse_utc
        missing = [n for n in ('tle_file', 'site', 'start_utc') if getattr(self, n) in (None, '')]
        if missing:
            raise ConfigError(f'source motion tle needs {", ".join("source." + n for n in missing)}')
        site = _finite_vector('site', self.site, 3)
        object.__setattr__(self, 'site', site)
        start = parse_utc(self.start_utc)
        object.__setattr__(self, 'start_utc', start.isoformat().replace('+00:00', 'Z'))
        sat = None if self.satellite is None else str(self.satellite)
        return Ephemeris(load_tle(self.tle_file, sat), Site(*site, i_azimuth_deg=self.i_azimuth_deg), start)

    @property
    def ephemeris(self):
        """The :class:`antenna_es.core.ephemeris.Ephemeris` of a ``tle`` source (None otherwise)."""
        return self._ephemeris

    @property
    def is_static(self) -> bool:
        """True when the direction never changes (callers may compute it once)."""
        return self.motion == 'static' or (self.motion == 'drift' and self.drift_rate == (0.0, 0.0)) or (
            self.motion == 'step' and not self.steps)

    # -- the motions ---------------------------------------------------------
    def _leo_direction(self, t: float) -> np.ndarray:
        z_min = np.pi / 2 - self.peak_elevation
        az = self.pass_azimuth
        p0 = angles_to_direction(np.array([z_min, az]))
        tangent = np.array([-np.sin(az), np.cos(az), 0.0])
        t_peak = self.pass_duration / 2 if self.pass_peak_time is None else self.pass_peak_time
        s = np.pi / self.pass_duration * (t - t_peak)
        s = np.clip(s, -np.pi / 2, np.pi / 2)        # held on the horizon before and after the pass
        return np.cos(s) * p0 + np.sin(s) * tangent

    def _waypoint_direction(self, t: float) -> np.ndarray:
        table = self._table
        if t <= table[0, 0]:
            return angles_to_direction(table[0, 1:])
        if t >= table[-1, 0]:
            return angles_to_direction(table[-1, 1:])
        i = int(np.searchsorted(table[:, 0], t, side='right')) - 1
        a = angles_to_direction(table[i, 1:])
        b = angles_to_direction(table[i + 1, 1:])
        frac = (t - table[i, 0]) / (table[i + 1, 0] - table[i, 0])
        omega = np.arccos(np.clip(a @ b, -1.0, 1.0))
        if omega < 1e-12:
            return a
        return (np.sin((1 - frac) * omega) * a + np.sin(frac * omega) * b) / np.sin(omega)

    def direction_at(self, t: float = 0.0) -> np.ndarray:
        """Unit direction to the source at time ``t`` (s)."""
        if self.motion == 'tle':
            return self._ephemeris.direction(float(t))
        if self.motion == 'leo_pass':
            return self._leo_direction(t)
        if self.motion == 'waypoints':
            return self._waypoint_direction(t)
        if self.motion == 'static' and self.direction is not None:
            d = np.asarray(self.direction, dtype=float)
            return d / np.linalg.norm(d)
        return angles_to_direction(self.theta_at(t))

    def theta_at(self, t: float) -> np.ndarray:
        """Nominal (θ1, θ2) of the motion at ``t`` (before the round trip through a direction)."""
        base = np.asarray(self.theta, dtype=float)
        if self.motion == 'drift':
            return base + np.asarray(self.drift_rate) * t
        if self.motion == 'step':
            offset = np.zeros(2)
            for t_step, d1, d2 in self.steps:
                if t >= t_step:
                    offset += (d1, d2)
            return base + offset
        if self.motion in ('leo_pass', 'waypoints', 'tle'):
            return direction_to_angles(self.direction_at(t))
        return base

    def angles_at(self, t: float = 0.0) -> np.ndarray:
        """The source's (θ1, θ2) at time ``t``, recovered from its direction."""
        return direction_to_angles(self.direction_at(t))
