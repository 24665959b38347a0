"""Acquisition search (issue 16): find the beacon before extremum seeking can feel it.

A few beamwidths off the beacon the received power is flat at the receiver's
noise floor, so ES has no gradient to climb.  As an antenna control unit
does, the dish first searches a pattern around a pointing estimate, then
hands over to peaking once the beacon is found (docs/acquisition.md):

:class:`SearchParams`         the search's parameters, in beamwidths, rad/s, dB and s.
:class:`SearchPattern`        a spiral or expanding square around a centre, as a joint
                              target ``(θ, θ̇, θ̈)`` of time, within the joint rate and
                              acceleration limits; it ends at rest once its disc is covered.
:class:`AcquisitionDetector`  says *acquired* when the despiked power has stayed
                              ``margin_db`` above the floor (given or learned) for ``dwell_s``;
                              keeps the best power seen and the encoder angles where it was.
:class:`Acquisition`          the search mode: the pattern until the detector fires, then a
                              cross scan (a pass along θ1, one along θ2) through the best point,
                              ending at rest on the best point of the last pass.

Offsets are laid out on the sky in the tangent plane at the centre (x along
the azimuth direction, y along increasing θ1) and mapped to joint angles
exactly, so an azimuth offset x becomes about ``x / sin θ1`` of θ2.  Pure
numpy: the node, the headless loop and the tests call the same code.
"""
from __future__ import annotations

import math
from bisect import bisect_right
from collections import deque
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from antenna_es.core.geometry import boresight, direction_to_angles
from antenna_es.errors import ConfigError

__all__ = ['PATTERNS', 'PHASES', 'JointTarget', 'SearchParams', 'SearchPattern', 'AcquisitionDetector', 'Acquisition',
           'plane_to_angles', 'angles_to_plane']

PATTERNS = ('spiral', 'square')
PHASES = ('search', 'brake', 'refine', 'done', 'exhausted')
# Square: corners blended by arcs of _BLEND × the leg spacing; the farthest point from such a path (off a
# corner's diagonal) is _SQUARE_COVER × the spacing away, so the legs sit step / (2 _SQUARE_COVER) apart.
_BLEND = 0.5
_SQUARE_COVER = (math.sqrt(2.0) + (math.sqrt(2.0) - 1.0) * _BLEND) / (1.0 + math.sqrt(2.0))
_SAMPLES_PER_STEP = 80        # path samples per step (the spiral's centre turns in ~step/12)
_CENTRIPETAL_SHARE = 0.5      # share of max_accel the path's curvature may take; the rest speeds up and brakes


class JointTarget(NamedTuple):
    """Joint target: angles (rad), rates (rad/s), accelerations (rad/s²), each ``(θ1, θ2)``."""

    theta: np.ndarray
    theta_dot: np.ndarray
    theta_ddot: np.ndarray


def _number(name: str, value, unit: str, low: float = 0.0, high: float = math.inf,
            low_ok: bool = False) -> float:
    ok_type = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
    v = float(value) if ok_type else math.nan
    if not (math.isfinite(v) and (v >= low if low_ok else v > low) and v <= high):
        rng = f'{">=" if low_ok else ">"} {low:g}' + (f' and <= {high:g}' if math.isfinite(high) else '')
        raise ConfigError(f'search.{name} must be a finite number {rng} ({unit}), got {value!r}')
    return v


@dataclass(frozen=True)
class SearchParams:
    """Parameters of the acquisition search (defaults and reasons: docs/acquisition.md).

    Sizes and speeds on the sky are in beamwidths (θ3dB) so one set fits every dish; joint limits in rad/s
    and rad/s²; power in dB; times in s.
    """

    pattern: str = 'spiral'        # 'spiral' (Archimedean) or 'square' (expanding square, blended corners)
    extent: float = 5.0            # beamwidths: radius of the disc searched around the centre
    step: float = 0.6              # beamwidths: no point of the disc is farther than step/2 from the path
    speed: float = 3.0             # beamwidths/s along the search path, on the sky
    max_rate: float = 0.2          # rad/s: no joint rate the pattern asks for is larger
    max_accel: float = 0.5         # rad/s²: nor any joint acceleration
    margin_db: float = 6.0         # dB above the floor for acquisition
    dwell_s: float = 0.2           # s the despiked power must stay above floor + margin
    lost_timeout_s: float = 10.0   # s below floor + margin after acquisition before the beacon is lost
    floor_quantile: float = 0.1    # the learned floor: this quantile of the powers seen while searching
    floor_learn_s: float = 1.0     # s of samples before a learned floor is used
    despike: int = 5               # samples in the running median that removes single spikes (odd)
    refine_extent: float = 2.0     # beamwidths: half length of each cross-scan pass
    refine_speed: float = 1.5      # beamwidths/s along the cross-scan passes
    min_zenith: float = math.radians(5.0)   # rad: the search keeps this far from the zenith (and nadir)

    def __post_init__(self) -> None:
        if self.pattern not in PATTERNS:
            raise ConfigError(f'search.pattern {self.pattern!r} is unknown; allowed: {", ".join(PATTERNS)}')
        checks = {
            'extent': ('beamwidths', 0.0, 100.0, False),
            'step': ('beamwidths', 0.0, 2.0, False),
            'speed': ('beamwidths/s', 0.0, math.inf, False),
            'max_rate': ('rad/s', 0.0, math.inf, False),
            'max_accel': ('rad/s²', 0.0, math.inf, False),
            'margin_db': ('dB', 0.0, math.inf, False),
            'dwell_s': ('s', 0.0, math.inf, True),
            'lost_timeout_s': ('s', 0.0, math.inf, False),
            'floor_quantile': ('a fraction', 0.0, 0.5, False),
            'floor_learn_s': ('s', 0.0, math.inf, False),
            'refine_extent': ('beamwidths', 0.0, 100.0, False),
            'refine_speed': ('beamwidths/s', 0.0, math.inf, False),
            'min_zenith': ('rad', 0.0, math.pi / 4, True),
        }
        for name, (unit, low, high, low_ok) in checks.items():
            object.__setattr__(self, name, _number(name, getattr(self, name), unit, low, high, low_ok))
        d = self.despike
        if isinstance(d, bool) or not isinstance(d, (int, np.integer)) or d < 1 or d % 2 == 0:
            raise ConfigError(f'search.despike must be an odd whole number >= 1 (samples), got {d!r}')
        object.__setattr__(self, 'despike', int(d))

    def peak_torque(self, plant) -> tuple[float, float]:
        """Upper bound of the torque (N·m, per joint) that following the pattern takes on ``plant``
        (:class:`~antenna_es.core.plant.PlantParams`): largest inertia × max_accel, damping × max_rate and
        the gimbal's centrifugal terms; the tracking loop's feedback comes on top."""
        ix, iy, iz = plant.inertia
        d1, d2 = plant.damping
        a, w = self.max_accel, self.max_rate
        big = max(ix, iy, iz)
        gyro = abs(ix - iz) * w * w
        return iy * a + d1 * w + 0.5 * gyro, big * a + d2 * w + gyro

    def check_torque(self, plant, max_torque, share: float = 0.75) -> None:
        """ConfigError unless :meth:`peak_torque` is within ``share`` of ``max_torque`` (N·m, per joint,
        the supervisor's saturation): the rest is left to the tracking loop's feedback."""
        need = self.peak_torque(plant)
        for i, (n, m) in enumerate(zip(need, np.broadcast_to(np.asarray(max_torque, float), (2,)))):
            if n > share * m:
                raise ConfigError(f'search.max_accel {self.max_accel:g} rad/s² and search.max_rate '
                                  f'{self.max_rate:g} rad/s need up to {n:.3g} N·m on joint {i + 1}, more than '
                                  f'{share:.0%} of its max_torque {m:g} N·m; lower them')


# --------------------------------------------------------------------------
# The sky's tangent plane at a centre and joint angles
# --------------------------------------------------------------------------
def _frame(centre) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    c1, c2 = float(centre[0]), float(centre[1])
    b0 = boresight(np.array([c1, c2]))
    e_zen = np.array([math.cos(c1) * math.cos(c2), math.cos(c1) * math.sin(c2), -math.sin(c1)])
    e_az = np.array([-math.sin(c2), math.cos(c2), 0.0])
    return b0, e_az, e_zen


def plane_to_angles(centre, xy) -> np.ndarray:
    """Joint angles ``(..., 2)`` of offsets ``xy`` (rad on the sky, x along azimuth, y along θ1) in the
    tangent plane at ``centre`` (exponential map); θ2 is kept within π of the centre's."""
    xy = np.asarray(xy, dtype=float)
    b0, e_az, e_zen = _frame(centre)
    rho = np.hypot(xy[..., 0], xy[..., 1])
    sinc = np.where(rho > 1e-12, np.sin(rho) / np.where(rho > 1e-12, rho, 1.0), 1.0)
    d = (np.cos(rho)[..., None] * b0 + (sinc * xy[..., 0])[..., None] * e_az
         + (sinc * xy[..., 1])[..., None] * e_zen)
    ang = direction_to_angles(d)
    c2 = float(centre[1])
    ang[..., 1] = c2 + np.mod(ang[..., 1] - c2 + math.pi, 2 * math.pi) - math.pi
    return ang


def angles_to_plane(centre, theta) -> np.ndarray:
    """Inverse of :func:`plane_to_angles`: tangent-plane offsets (rad) of joint angles ``theta``."""
    b0, e_az, e_zen = _frame(centre)
    d = boresight(np.asarray(theta, dtype=float))
    x, y = d @ e_az, d @ e_zen
    s = np.hypot(x, y)
    rho = np.arctan2(s, d @ b0)
    scale = np.where(s > 1e-15, rho / np.where(s > 1e-15, s, 1.0), 1.0)
    return np.stack([x * scale, y * scale], axis=-1)


def _disc_bounds(centre, radius: float, n: int = 72) -> tuple[np.ndarray, np.ndarray]:
    """Joint-angle bounding box of the disc of ``radius`` (rad on the sky) around ``centre``."""
    a = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    edge = plane_to_angles(centre, radius * np.stack([np.cos(a), np.sin(a)], axis=-1))
    edge = np.vstack([edge, np.asarray(centre, float)[None, :]])
    pad = radius * (1.0 - math.cos(math.pi / n)) * 2.0
    return edge.min(axis=0) - pad, edge.max(axis=0) + pad


def _check_disc(centre, radius: float, params: SearchParams, soft_limits, what: str) -> None:
    c1 = float(centre[0])
    mz = params.min_zenith
    if c1 - radius < mz or c1 + radius > math.pi - mz:
        raise ConfigError(
            f'{what} reaches {math.degrees(radius):.3g}° around θ1 = {math.degrees(c1):.4g}°, within '
            f'{math.degrees(mz):.3g}° (search.min_zenith) of the zenith or nadir, where the azimuth rate grows '
            f'as 1/sin θ1; allowed: θ1 in [{math.degrees(mz + radius):.4g}°, '
            f'{math.degrees(math.pi - mz - radius):.4g}°] for this extent (or a smaller search.extent)')
    if soft_limits is None:
        return
    lo, hi = (np.broadcast_to(np.asarray(v, dtype=float), (2,)) for v in soft_limits)
    blo, bhi = _disc_bounds(centre, radius)
    for i, name in enumerate(('θ1 (tilt)', 'θ2 (azimuth)')):
        if blo[i] < lo[i] or bhi[i] > hi[i]:
            raise ConfigError(f'{what} spans {name} [{blo[i]:.4f}, {bhi[i]:.4f}] rad, outside the soft limits '
                              f'[{lo[i]:g}, {hi[i]:g}] rad; move the centre or lower search.extent')


# --------------------------------------------------------------------------
# A path in joint space with a speed profile along it, rest to rest
# --------------------------------------------------------------------------
class _Segment:
    """Joint angles Θ(σ) sampled along arc length σ (rad on the sky) and a profile of ṡ² that keeps the
    sky speed, every joint rate and every joint acceleration within bounds; constant s̈ between samples."""

    def __init__(self, sigma, theta, d1, d2, u) -> None:
        self.sigma, self.theta, self.d1, self.d2, self.u = sigma, theta, d1, d2, u
        v = np.sqrt(u)
        ds = np.diff(sigma)
        speed_sum = v[:-1] + v[1:]
        dt = np.where(speed_sum > 0, 2.0 * ds / np.where(speed_sum > 0, speed_sum, 1.0), 0.0)
        self.t = np.concatenate([[0.0], np.cumsum(dt)])
        self.duration = float(self.t[-1])
        # plain floats for the per-period evaluation (numpy's per-call cost dominates on 2-vectors)
        self._t_list, self._s_list, self._u_list = self.t.tolist(), sigma.tolist(), u.tolist()
        self._th, self._d1, self._d2 = theta.tolist(), d1.tolist(), d2.tolist()

    @classmethod
    def along(cls, theta: np.ndarray, sigma: np.ndarray, speed: float, max_rate: float,
              max_accel: float) -> '_Segment':
        """Rest to rest along the sampled path ``theta`` (N, 2) at sky speeds up to ``speed`` (rad/s)."""
        d1 = np.gradient(theta, sigma, axis=0, edge_order=2)
        d2 = np.gradient(d1, sigma, axis=0, edge_order=2)
        g1 = np.max(np.abs(d1), axis=1)
        g2 = np.max(np.abs(d2), axis=1)
        lim = np.minimum(speed * speed, (max_rate / np.maximum(g1, 1e-12)) ** 2)
        lim = np.minimum(lim, _CENTRIPETAL_SHARE * max_accel / np.maximum(g2, 1e-12))
        acc = (1.0 - _CENTRIPETAL_SHARE) * max_accel / np.maximum(g1, 1e-12)     # bound of s̈, rad/s²
        inc = 2.0 * np.minimum(acc[:-1], acc[1:]) * np.diff(sigma)                # bound of the change of ṡ²
        lim[0] = lim[-1] = 0.0
        c = np.concatenate([[0.0], np.cumsum(inc)])
        u = c + np.minimum.accumulate(lim - c)                                    # forward: speed up
        cb = c[-1] - c
        u = cb + np.minimum.accumulate((u - cb)[::-1])[::-1]                      # backward: brake
        return cls(sigma, theta, d1, d2, np.maximum(u, 0.0))

    @classmethod
    def still(cls, point) -> '_Segment':
        """At rest at ``point``."""
        theta = np.vstack([point, point]).astype(float)
        z = np.zeros_like(theta)
        return cls(np.zeros(2), theta, z, z, np.zeros(2))

    def _locate(self, tau: float) -> tuple[int, float, float, float]:
        """Sample index k, σ, ṡ, s̈ at local time ``tau``."""
        sig = self._s_list
        n = len(sig)
        if tau >= self.duration:
            return n - 2, sig[-1], 0.0, 0.0
        k = min(max(bisect_right(self._t_list, tau) - 1, 0), n - 2)
        ds = sig[k + 1] - sig[k]
        uk = self._u_list[k]
        a = (self._u_list[k + 1] - uk) / (2.0 * ds) if ds > 0 else 0.0
        v = math.sqrt(uk)
        tl = max(0.0, tau - self._t_list[k])
        return k, sig[k] + v * tl + 0.5 * a * tl * tl, max(0.0, v + a * tl), a

    def _blend(self, k: int, s: float) -> tuple[list, list, list]:
        """Θ, Θ', Θ'' at σ = ``s`` in sample interval k (linear in σ)."""
        sig = self._s_list
        ds = sig[k + 1] - sig[k]
        w = min(max((s - sig[k]) / ds, 0.0), 1.0) if ds > 0 else 1.0
        out = []
        for arr in (self._th, self._d1, self._d2):
            a, b = arr[k], arr[k + 1]
            out.append([a[0] + w * (b[0] - a[0]), a[1] + w * (b[1] - a[1])])
        return out[0], out[1], out[2]

    def at(self, tau: float) -> JointTarget:
        k, s, sd, sdd = self._locate(tau)
        th, d1, d2 = self._blend(k, s)
        sd2 = sd * sd
        return JointTarget(np.array(th), np.array([d1[0] * sd, d1[1] * sd]),
                           np.array([d2[0] * sd2 + d1[0] * sdd, d2[1] * sd2 + d1[1] * sdd]))

    def index_at(self, tau: float) -> int:
        return self._locate(tau)[0]

    def brake(self, tau: float, max_accel: float) -> '_Segment':
        """From the state at ``tau`` to rest as soon as the acceleration limit allows, along this path."""
        k, s, sd, _ = self._locate(tau)
        th, d1, d2 = self._blend(k, s)
        sigma = np.concatenate([[s], self.sigma[k + 1:]])
        theta = np.vstack([th, self.theta[k + 1:]])
        dd1 = np.vstack([d1, self.d1[k + 1:]])
        dd2 = np.vstack([d2, self.d2[k + 1:]])
        acc = (1.0 - _CENTRIPETAL_SHARE) * max_accel / np.maximum(np.max(np.abs(dd1), axis=1), 1e-12)
        inc = 2.0 * np.minimum(acc[:-1], acc[1:]) * np.diff(sigma)
        decel = sd * sd - np.concatenate([[0.0], np.cumsum(inc)])          # ṡ² braking at the limit
        u = np.minimum(np.concatenate([[sd * sd], self.u[k + 1:]]), decel)
        stop = int(np.argmax(u <= 0.0))                 # (the path itself ends at rest)
        if stop == 0:
            return _Segment.still(th)
        u = np.maximum(u[:stop + 1], 0.0)
        sig = sigma[:stop + 1].copy()
        th = theta[:stop + 1].copy()
        if decel[stop] < 0.0 < decel[stop - 1]:         # rest comes inside the last interval: end there
            frac = decel[stop - 1] / inc[stop - 1]
            sig[stop] = sig[stop - 1] + frac * (sig[stop] - sig[stop - 1])
            th[stop] = theta[stop - 1] + frac * (theta[stop] - theta[stop - 1])
        return _Segment(sig, th, dd1[:stop + 1], dd2[:stop + 1], u)


def _line(centre, start_xy, end_xy, ds: float) -> tuple[np.ndarray, np.ndarray]:
    """Joint angles along the straight tangent-plane line ``start_xy`` → ``end_xy`` at ``centre``."""
    start_xy, end_xy = np.asarray(start_xy, float), np.asarray(end_xy, float)
    length = float(np.hypot(*(end_xy - start_xy)))
    n = max(3, int(math.ceil(length / ds)) + 1)
    sigma = np.linspace(0.0, length, n)
    f = (sigma / length)[:, None] if length > 0 else np.zeros((n, 1))
    return plane_to_angles(centre, start_xy + f * (end_xy - start_xy)), sigma


def _move(start, end, ds: float, speed: float, params: SearchParams) -> _Segment:
    """Rest to rest from joint angles ``start`` to ``end`` along the great circle between them."""
    start = np.asarray(start, float)
    end = np.asarray(end, float)
    a = angles_to_plane(end, start)
    theta, sigma = _line(end, a, [0.0, 0.0], ds)
    theta[0], theta[-1] = start, end                # exactly: the reference stays continuous
    if sigma[-1] < 1e-12:
        return _Segment.still(end)
    return _Segment.along(theta, sigma, speed, params.max_rate, params.max_accel)


# --------------------------------------------------------------------------
# The search patterns
# --------------------------------------------------------------------------
def _spiral(step: float, radius_end: float, ds: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Archimedean spiral r = bφ (b = step/2π) from the centre to ``radius_end`` (rad), sampled every
    ``ds`` of arc length: tangent-plane points, σ and each sample's covered radius."""
    b = step / (2 * math.pi)
    arc = lambda p: 0.5 * b * (p * np.sqrt(1 + p * p) + np.arcsinh(p))
    phi_end = radius_end / b
    total = float(arc(phi_end))
    sigma = np.linspace(0.0, total, max(3, int(math.ceil(total / ds)) + 1))
    phi = np.sqrt(2 * sigma / b)
    for _ in range(30):                       # Newton on arc(φ) = σ from the large-φ guess
        phi = np.clip(phi - (arc(phi) - sigma) / (b * np.sqrt(1 + phi * phi)), 0.0, phi_end)
    r = b * phi
    xy = np.stack([r * np.cos(phi), r * np.sin(phi)], axis=-1)
    # a point at radius ρ lies between two turns; the outer one (≤ ρ + step) is traced once r passes it
    cover = np.maximum(r - step, 0.0)
    cover[-1] = radius_end - 0.5 * step
    return xy, sigma, cover


def _square(step: float, extent: float, ds: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Expanding square from the centre: legs of 1, 1, 2, 2, 3, ... × g along +x, +y, −x, −y, corners
    blended by arcs of radius _BLEND g, until the ring of half-size K g ≥ ``extent`` is closed."""
    g = step / (2 * _SQUARE_COVER)
    rc = _BLEND * g
    n_rings = max(1, int(math.ceil(extent / g - 1e-9)))
    dirs = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
    corners = [np.zeros(2)]
    lengths = []
    n_legs = 4 * n_rings + 1
    for leg in range(1, n_legs + 1):
        length = math.ceil(leg / 2) * g if leg < n_legs else 2 * n_rings * g   # the last leg: to (Kg, −Kg)
        corners.append(corners[-1] + length * dirs[(leg - 1) % 4])
        lengths.append(length)
    # primitives: (kind, data, length); a leg shortened by rc at each blended end
    prims = []
    ring_done = []                     # (arc length at which ring k is closed, its half-size k g)
    pos = 0.0
    for leg in range(n_legs):
        a, b = corners[leg], corners[leg + 1]
        d = dirs[leg % 4]
        cut0 = rc if leg > 0 else 0.0
        cut1 = rc if leg < n_legs - 1 else 0.0
        p0, p1 = a + cut0 * d, b - cut1 * d
        if leg % 4 == 0 and leg > 0:   # leg 4k+1 (1-based) closes ring k where it reaches x = k g
            k = leg // 4
            ring_done.append((pos + 2 * k * g - cut0, k * g))
        prims.append(('line', (p0, d), float(np.hypot(*(p1 - p0)))))
        pos += prims[-1][2]
        if leg < n_legs - 1:
            d_next = dirs[(leg + 1) % 4]
            centre = b - rc * d + rc * d_next
            start_angle = math.atan2(*(p1 - centre)[::-1])
            prims.append(('arc', (centre, start_angle), 0.5 * math.pi * rc))
            pos += 0.5 * math.pi * rc
    total = pos
    sigma = np.linspace(0.0, total, max(3, int(math.ceil(total / ds)) + 1))
    xy = np.empty((len(sigma), 2))
    starts = np.concatenate([[0.0], np.cumsum([p[2] for p in prims])])
    idx = np.clip(np.searchsorted(starts, sigma, side='right') - 1, 0, len(prims) - 1)
    for i, (kind, data, _) in enumerate(prims):
        m = idx == i
        loc = sigma[m] - starts[i]
        if kind == 'line':
            p0, d = data
            xy[m] = p0 + loc[:, None] * d
        else:
            c, a0 = data
            ang = a0 + loc / rc                 # counter-clockwise: the square turns left at every corner
            xy[m] = c + rc * np.stack([np.cos(ang), np.sin(ang)], axis=-1)
    cover = np.zeros(len(sigma))
    for s_done, half in ring_done:
        cover[sigma >= s_done - 1e-12] = half
    return xy, sigma, cover


class SearchPattern:
    """A search pattern around ``centre`` (joint angles, rad) starting at rest at ``t0`` (s).

    ``beamwidth``: θ3dB in rad (:attr:`PowerParams.beamwidth`).  The pattern starts at the centre with zero
    speed, speeds up to ``params.speed`` as the curvature and the joint limits allow, and **ends** at rest at
    its outer edge once its disc (radius ``extent``) is covered; after that :meth:`target` holds the end
    point.  ``soft_limits``: ``(lower, upper)`` joint angles (rad) the whole pattern must stay within.
    Raises ConfigError when the pattern comes within ``min_zenith`` of the zenith, leaves the soft limits
    or asks for a sky speed faster than ``max_rate``.
    """

    def __init__(self, params: SearchParams, beamwidth: float, centre, t0: float = 0.0,
                 soft_limits=None) -> None:
        self.params = params
        self.beamwidth = _beamwidth(beamwidth)
        self.centre = _angles('search centre', centre)
        self.t0 = _time('t0', t0)
        bw = self.beamwidth
        if params.speed * bw > params.max_rate:
            raise ConfigError(f'search.speed {params.speed:g} beamwidths/s is {params.speed * bw:.3g} rad/s, '
                              f'faster than search.max_rate {params.max_rate:g} rad/s; lower it')
        step, extent = params.step * bw, params.extent * bw
        if params.pattern == 'spiral':
            radius = extent + 0.5 * step
        else:
            g = step / (2 * _SQUARE_COVER)
            radius = math.sqrt(2.0) * math.ceil(extent / g - 1e-9) * g
        _check_disc(self.centre, radius, params, soft_limits, f'the {params.pattern} search')
        ds = step / _SAMPLES_PER_STEP
        build = _spiral if params.pattern == 'spiral' else _square
        xy, sigma, cover = build(step, extent + 0.5 * step if params.pattern == 'spiral' else extent, ds)
        self._cover = cover / bw
        self.segment = _Segment.along(plane_to_angles(self.centre, xy), sigma, params.speed * bw,
                                      params.max_rate, params.max_accel)
        self.duration = self.segment.duration
        self.t_end = self.t0 + self.duration

    def target(self, t: float) -> JointTarget:
        """Joint target at time ``t`` (s); before ``t0`` the centre at rest, after the end the end point."""
        return self.segment.at(max(0.0, t - self.t0))

    def covered_radius(self, t: float) -> float:
        """Radius (beamwidths) of the disc around the centre that the path up to ``t`` covers: every point
        of it within step/2 of the path traced so far."""
        if t < self.t0:
            return 0.0
        return float(self._cover[self.segment.index_at(t - self.t0) if t < self.t_end else -1])

    def covered(self, t: float) -> bool:
        """Whether the whole disc of ``extent`` beamwidths has been covered by ``t``."""
        return t >= self.t_end

    @property
    def path(self) -> np.ndarray:
        """The pattern's path as joint angles, (N, 2) rad."""
        return self.segment.theta


def _beamwidth(value) -> float:
    v = float(value) if isinstance(value, (int, float, np.integer, np.floating)) else math.nan
    if not (math.isfinite(v) and 0 < v < math.pi / 4):
        raise ConfigError(f'beamwidth must be a finite angle in (0, π/4) rad, got {value!r}')
    return v


def _angles(name: str, value) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        a = np.full(1, np.nan)
    if a.shape != (2,) or not np.all(np.isfinite(a)):
        raise ConfigError(f'{name} must be two finite joint angles (θ1, θ2) in rad, got {value!r}')
    return a


def _time(name: str, value) -> float:
    v = float(value) if isinstance(value, (int, float, np.integer, np.floating)) else math.nan
    if not math.isfinite(v):
        raise ConfigError(f'{name} must be a finite time (s), got {value!r}')
    return v


# --------------------------------------------------------------------------
# The detector
# --------------------------------------------------------------------------
class AcquisitionDetector:
    """Acquisition test on power samples (dBm) and the encoder angles they were measured at.

    Each sample goes through a running median of ``despike`` samples (a single spike, up or down, never
    reaches the test).  *Acquired* (latched) once the despiked power has stayed ≥ floor + ``margin_db``
    for ``dwell_s``.  The floor is ``floor_dbm`` if given, else the ``floor_quantile`` of the samples seen
    before acquisition, used once ``floor_learn_s`` of them are in (frozen at acquisition; a run that was
    above a floor learned later counts then).  The best despiked power and the angles of that very sample
    are kept for the hand-over.  :meth:`lost` says when, after acquisition, the despiked power has been
    below the threshold for longer than ``lost_timeout_s``.
    """

    _BUFFER = 8192           # samples kept to learn the floor (every stride-th, stride doubling when full)
    _REFRESH = 32            # samples between two floor updates

    def __init__(self, params: SearchParams, floor_dbm: float | None = None) -> None:
        self.params = params
        if floor_dbm is not None:
            floor_dbm = float(floor_dbm)
            if not math.isfinite(floor_dbm):
                raise ConfigError(f'the acquisition floor must be a finite power (dBm) or None, got {floor_dbm!r}')
        self._given_floor = floor_dbm
        self._floor = floor_dbm
        self._recent: deque = deque(maxlen=params.despike)
        self._window: deque = deque()         # (t, despiked power), increasing powers: the window's minimum
        self._buf = np.empty(self._BUFFER)
        self._n_buf = 0
        self._stride = 1
        self._seen = 0
        self._t_first: float | None = None
        self._run_best = -math.inf            # best despiked power held over a whole dwell so far
        self.acquired = False
        self.acquired_at: float | None = None
        self.best_power = -math.inf
        self.best_angles: np.ndarray | None = None
        self.best_time: float | None = None
        self.last_power = -math.inf           # the last despiked power and its angles
        self.last_angles: np.ndarray | None = None
        self.present = False                  # the last despiked power was above the threshold
        self._t_above: float | None = None

    @property
    def floor(self) -> float | None:
        """The floor (dBm) in use: given, learned, or None while it is still being learned."""
        return self._floor

    @property
    def threshold(self) -> float | None:
        return None if self._floor is None else self._floor + self.params.margin_db

    def update(self, t: float, power: float, theta) -> bool:
        """Take one sample: time (s), power (dBm), the encoder angles at its measurement; True once acquired.
        A sample whose power or angles are not finite is skipped."""
        power = float(power)
        angles = np.array(theta, dtype=float)
        if not (math.isfinite(power) and angles.shape == (2,) and math.isfinite(angles[0] + angles[1])):
            return self.acquired
        prm = self.params
        if self._t_first is None:
            self._t_first = t
        self._recent.append((power, t, angles))
        if self._given_floor is None and not self.acquired:
            self._learn(t, power)
        if len(self._recent) < prm.despike:           # a median only once its window is full
            return self.acquired
        ranked = sorted(self._recent, key=lambda s: s[0])
        p, _, angles = ranked[prm.despike // 2]
        self.last_power, self.last_angles = p, angles
        if p > self.best_power:
            self.best_power, self.best_angles, self.best_time = p, angles, t
        win = self._window
        while win and win[-1][1] >= p:
            win.pop()
        win.append((t, p))
        while win[0][0] < t - prm.dwell_s:
            win.popleft()
        if t - self._t_first >= prm.dwell_s:
            self._run_best = max(self._run_best, win[0][1])
        thr = self.threshold
        self.present = thr is not None and p >= thr
        if self.present:
            self._t_above = t
        if not self.acquired and thr is not None and self._run_best >= thr:
            self.acquired, self.acquired_at, self._t_above = True, t, t
        return self.acquired

    def _learn(self, t: float, power: float) -> None:
        self._seen += 1
        if self._seen % self._stride == 0:
            if self._n_buf == self._BUFFER:
                self._buf[:self._BUFFER // 2] = self._buf[::2]
                self._n_buf = self._BUFFER // 2
                self._stride *= 2
            self._buf[self._n_buf] = power
            self._n_buf += 1
        if t - self._t_first >= self.params.floor_learn_s and (self._floor is None or self._seen % self._REFRESH == 0):
            self._floor = float(np.quantile(self._buf[:self._n_buf], self.params.floor_quantile))

    def lost(self, t: float) -> bool:
        """After acquisition: the despiked power has been below the threshold for more than lost_timeout_s."""
        return (self.acquired and self._t_above is not None
                and t - self._t_above > self.params.lost_timeout_s)


# --------------------------------------------------------------------------
# The search mode
# --------------------------------------------------------------------------
class Acquisition:
    """The search mode from a pointing estimate ``centre`` (joint angles, rad) at ``t0`` (s).

    Phases: ``search`` (the pattern) → on acquisition ``brake`` (to rest along the pattern) → ``refine``
    (a pass of ±refine_extent along θ1 through the detector's best point, then one along θ2 through the
    first pass's best point: for a round beam the second crosses the peak) → ``done``: at rest on the
    best point of the last pass, :attr:`best_angles`, where peaking takes over with no motion to undo.  If
    the pattern ends without acquisition the phase is ``exhausted`` (holding the end point; a floor learned
    later can still acquire).  Call :meth:`update` every control period; the target it returns is
    continuous in angle and rate throughout.  ConfigError up front when the pattern or the passes could
    come near the zenith or leave ``soft_limits``.
    """

    def __init__(self, params: SearchParams, beamwidth: float, centre, t0: float = 0.0,
                 floor_dbm: float | None = None, soft_limits=None) -> None:
        self.params = params
        self.pattern = SearchPattern(params, beamwidth, centre, t0, soft_limits)
        bw = self.pattern.beamwidth
        outer = (params.extent + params.step) * bw * (math.sqrt(2.0) if params.pattern == 'square' else 1.0)
        low = math.sin(max(params.min_zenith, self.pattern.centre[0] - outer))
        # braking at the sky rate the joints allow there, then both passes, and half a beamwidth to spare
        brake = (params.speed * bw) ** 2 / (2.0 * (1.0 - _CENTRIPETAL_SHARE) * params.max_accel * low)
        reach = outer + brake + math.sqrt(2.0) * params.refine_extent * bw + 0.5 * bw
        _check_disc(self.pattern.centre, reach, params, soft_limits, 'the search with its cross scans')
        self.detector = AcquisitionDetector(params, floor_dbm)
        self.phase = 'search'
        self._seg = self.pattern.segment
        self._t_seg = self.pattern.t0
        self._plan: list[tuple[str, int]] = []       # what follows the current segment
        self._step: tuple[str, int] | None = None    # ('move' | 'pass', axis) of the current refine segment
        self._pass_best = -math.inf
        self._pass_angles: np.ndarray | None = None
        self._through = self.pattern.centre
        self.pass_bests: list[tuple[float, np.ndarray]] = []   # (power, angles) of each finished pass
        self._ds = params.step * bw / _SAMPLES_PER_STEP
        self.detected_at: float | None = None
        self.done_at: float | None = None

    @property
    def best_angles(self) -> np.ndarray | None:
        """Where peaking should start: the last pass's best point once done, else the detector's best."""
        if self.pass_bests and self.phase == 'done':
            return self.pass_bests[-1][1]
        return self.detector.best_angles

    @property
    def best_power(self) -> float:
        if self.pass_bests and self.phase == 'done':
            return self.pass_bests[-1][0]
        return self.detector.best_power

    def update(self, t: float, power: float | None, theta) -> JointTarget:
        """One control period: the power sample (dBm; None or NaN: none this period) with the encoder
        angles it was measured at; returns the joint target at ``t``."""
        det = self.detector
        if power is not None and math.isfinite(power):
            det.update(t, power, theta)
            if self._step is not None and self._step[0] == 'pass' and det.last_power > self._pass_best:
                self._pass_best, self._pass_angles = det.last_power, det.last_angles
        if self.phase in ('search', 'exhausted'):
            if det.acquired:
                self.detected_at = t
                self._seg = self._seg.brake(t - self._t_seg, self.params.max_accel)
                self._t_seg = t
                self.phase = 'brake'
                self._plan = [('move', 0), ('pass', 0), ('move', 1), ('pass', 1), ('move', -1)]
            elif self.phase == 'search' and t >= self.pattern.t_end:
                self.phase = 'exhausted'
        while self.phase in ('brake', 'refine') and t - self._t_seg >= self._seg.duration:
            self._next(self._t_seg + self._seg.duration)
        return self._seg.at(t - self._t_seg)

    def _next(self, t_start: float) -> None:
        """The current segment ended at rest at ``t_start``: start the next one of the plan."""
        here = self._seg.theta[-1].copy()
        if self._step is not None and self._step[0] == 'pass':
            best = self._pass_angles if self._pass_angles is not None else here
            self.pass_bests.append((self._pass_best, np.array(best)))
        if not self._plan:
            self.phase, self._step, self.done_at = 'done', None, t_start
            return
        self.phase = 'refine'
        kind, axis = self._plan.pop(0)
        prm, bw = self.params, self.pattern.beamwidth
        if kind == 'move':            # a pass runs through the point its move was planned for
            self._through = np.array(self.detector.best_angles if not self.pass_bests else self.pass_bests[-1][1])
        through = self._through
        half = prm.refine_extent * bw
        if kind == 'move' and axis < 0:
            seg = _move(here, through, self._ds, prm.speed * bw, prm)
        elif kind == 'move':
            start = np.zeros(2)
            start[1 - axis] = -half                      # axis 0 (θ1) runs along y, axis 1 (θ2) along x
            seg = _move(here, plane_to_angles(through, start), self._ds, prm.speed * bw, prm)
        else:
            a, b = np.zeros(2), np.zeros(2)
            a[1 - axis], b[1 - axis] = -half, half
            theta, sigma = _line(through, a, b, self._ds)
            theta[0] = here
            seg = _Segment.along(theta, sigma, prm.refine_speed * bw, prm.max_rate, prm.max_accel)
            self._pass_best, self._pass_angles = -math.inf, None
        self._seg, self._t_seg, self._step = seg, t_start, (kind, axis)
