"""Received-power models and the cost ``h = p0 − p`` (paper Section 2.2).

``paper``     paper units: ``h(θ) = ½|θ − θd|² + offset`` and ``p = p_ref − h``,
              θd the source's (θ1, θ2); Section 4 uses offset 0.2.
``gaussian``  dBm: ``p = peak_dbm − 12 (α/θ3dB)²``, α the angle between the
              boresight b(θ) and the source direction (−3 dB at α = θ3dB/2).
``airy``      dBm: uniformly lit circular aperture, ``(2 J1(u)/u)²`` with its
              sidelobes, ``u = u½ sinα / sin(θ3dB/2)`` (u½ = 1.6163 puts the
              half-power point at θ3dB/2).

For the dB patterns the beamwidth comes from ``beamwidth`` or, when both
``dish_diameter`` (m) and ``frequency_hz`` are set, from the usual rule
θ3dB ≈ 70 λ/D degrees (a 1.2 m dish at 12 GHz: 1.46°).  The receiver chain
(:func:`received_power`: :func:`detect`, then :func:`read`) adds, in order: the
beacon offset (fading, dropouts; dB), the noise floor ``floor_dbm`` (summed in linear power, so nulls and
dropouts stay finite), zero-mean Gaussian noise ``noise_std`` (model unit)
from a caller-supplied seeded generator, and quantisation to
``quantization_db`` steps (e.g. 0.1 dB AGC steps; 0: none).  A receiver's
filter, reporting rate and delay sit between the two: :mod:`antenna_es.core.receiver`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from antenna_es.core.geometry import angle_between, boresight, direction_to_angles
from antenna_es.errors import ConfigError

POWER_MODELS = ('paper', 'gaussian', 'airy')
UNITS = {'paper': 'paper', 'gaussian': 'dBm', 'airy': 'dBm'}
# First root of (2 J1(u)/u)^2 = 1/2: the half-power argument of the Airy pattern.
AIRY_HALF_POWER_U = 1.616339948310703


@dataclass(frozen=True)
class PowerParams:
    """Parameters of a received-power model (see the module docstring)."""

    model: str = 'paper'
    p_ref: float = 1.0            # paper: p = p_ref − h
    offset: float = 0.2           # paper: the constant of h (h > 0 needs offset > 0)
    peak_dbm: float = -60.0       # gaussian, airy: power on boresight
    beamwidth: float = np.deg2rad(1.46)   # θ3dB, rad (gaussian, airy)
    floor_dbm: float = -200.0     # dB patterns: receiver noise floor, added in linear power
    noise_std: float = 0.0        # measurement noise, model unit
    dish_diameter: float | None = None   # m; with frequency_hz sets beamwidth = 70 λ/D deg
    frequency_hz: float | None = None
    quantization_db: float = 0.0  # receiver reading step (dB patterns); 0: none

    def __post_init__(self) -> None:
        for name in ('p_ref', 'offset', 'peak_dbm', 'beamwidth', 'floor_dbm', 'noise_std', 'quantization_db',
                     'dish_diameter', 'frequency_hz'):
            value = getattr(self, name)
            if value is None and name in ('dish_diameter', 'frequency_hz'):
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
                raise ConfigError(f'power.{name} must be a number, got {value!r}')
            object.__setattr__(self, name, float(value))
        if self.model not in POWER_MODELS:
            raise ConfigError(f'power model {self.model!r} is unknown; allowed: {", ".join(POWER_MODELS)}')
        if (self.dish_diameter is None) != (self.frequency_hz is None):
            raise ConfigError('power.dish_diameter and power.frequency_hz go together (both or neither)')
        if self.dish_diameter is not None:
            if not (np.isfinite(self.dish_diameter) and self.dish_diameter > 0
                    and np.isfinite(self.frequency_hz) and self.frequency_hz > 0):
                raise ConfigError('power.dish_diameter (m) and power.frequency_hz (Hz) must be finite and > 0')
            object.__setattr__(self, 'beamwidth', beamwidth_from_dish(self.dish_diameter, self.frequency_hz))
        for name in ('p_ref', 'offset', 'peak_dbm', 'beamwidth', 'floor_dbm', 'noise_std', 'quantization_db'):
            value = getattr(self, name)
            if not np.isfinite(value):
                raise ConfigError(f'power.{name} must be finite, got {value!r}')
        if self.beamwidth <= 0 or self.beamwidth >= np.pi:
            raise ConfigError(f'power.beamwidth must be in (0, π) rad, got {self.beamwidth!r}')
        if self.noise_std < 0:
            raise ConfigError(f'power.noise_std must be >= 0, got {self.noise_std!r}')
        if self.quantization_db < 0:
            raise ConfigError(f'power.quantization_db must be >= 0, got {self.quantization_db!r}')
        if self.model == 'paper' and self.quantization_db > 0:
            raise ConfigError('power.quantization_db applies to the dB patterns (gaussian, airy), not paper')

    @property
    def unit(self) -> str:
        return UNITS[self.model]


SPEED_OF_LIGHT = 299_792_458.0


def beamwidth_from_dish(diameter_m: float, frequency_hz: float) -> float:
    """θ3dB ≈ 70 λ/D degrees, in rad (the usual parabolic-dish rule of thumb)."""
    return float(np.deg2rad(70.0 * SPEED_OF_LIGHT / frequency_hz / diameter_m))


def pointing_error(theta: np.ndarray, source_direction: np.ndarray) -> np.ndarray:
    """Angle α between boresight b(θ) and the source direction, rad."""
    return angle_between(boresight(theta), source_direction)


def ideal_power(params: PowerParams, theta: np.ndarray, source_direction: np.ndarray,
                source_angles: np.ndarray | None = None) -> np.ndarray:
    """Noise-free received power at joint angles ``theta`` (shape ``(..., 2)``).

    ``source_angles``: ``direction_to_angles(source_direction)`` when the caller
    already has it (the paper model needs only the angles; a batch loop with a
    static source saves recomputing them every period).
    """
    theta = np.asarray(theta, dtype=float)
    if params.model == 'paper':
        a = direction_to_angles(source_direction) if source_angles is None else source_angles
        return paper_power(params, theta[..., 0], theta[..., 1], a[..., 0], a[..., 1])
    alpha = pointing_error(theta, source_direction)
    if params.model == 'gaussian':
        return params.peak_dbm - 12.0 * (alpha / params.beamwidth) ** 2
    from scipy import special  # (only the airy pattern needs it: not at import)
    u = AIRY_HALF_POWER_U * np.sin(alpha) / np.sin(0.5 * params.beamwidth)
    u_safe = np.where(np.abs(u) < 1e-8, 1.0, u)
    gain = np.where(np.abs(u) < 1e-8, 1.0, (2.0 * special.j1(u_safe) / u_safe) ** 2)
    return params.peak_dbm + 10.0 * np.log10(gain)


def paper_power(params: PowerParams, th1, th2, a1, a2):
    """The ``paper`` model at joint angles (th1, th2) for the source's angles (a1, a2): floats or
    arrays alike (the same IEEE operations in the same order, so the same bits either way)."""
    e1 = th1 - a1
    e2 = th2 - a2
    return params.p_ref - (0.5 * (e1 * e1 + e2 * e2) + params.offset)


def received_power(params: PowerParams, theta: np.ndarray, source_direction: np.ndarray,
                   rng: np.random.Generator | None = None, beacon_db: float = 0.0,
                   source_angles: np.ndarray | None = None) -> np.ndarray:
    """Measured power: pattern + beacon offset, noise floor, seeded noise, quantisation.

    ``source_angles`` as for :func:`ideal_power`.
    """
    return receiver(params, ideal_power(params, theta, source_direction, source_angles), rng, beacon_db)


def receiver(params: PowerParams, p, rng: np.random.Generator | None = None, beacon_db: float = 0.0):
    """The receiver chain on pattern power(s) ``p`` (array or float): :func:`detect` then :func:`read`."""
    return read(params, detect(params, p, beacon_db), rng)


def detect(params: PowerParams, p, beacon_db: float = 0.0):
    """What reaches the detector: pattern power ``p`` plus the beacon offset and the noise floor (the dB
    patterns; summed in linear power)."""
    if params.model != 'paper':
        with np.errstate(divide='ignore'):
            linear = 10.0 ** ((p + beacon_db) / 10.0) + 10.0 ** (params.floor_dbm / 10.0)
            return 10.0 * np.log10(linear)
    if beacon_db != 0.0:
        raise ConfigError('beacon fading/dropouts apply to the dB patterns (gaussian, airy), not paper')
    return p


def read(params: PowerParams, p, rng: np.random.Generator | None = None):
    """A reading of detected power ``p``: seeded measurement noise, then quantisation."""
    if params.noise_std > 0.0:
        if rng is None:
            raise ConfigError('power.noise_std > 0 needs a seeded random generator')
        p = p + params.noise_std * rng.standard_normal(np.shape(p))
    if params.quantization_db > 0.0:
        p = np.round(p / params.quantization_db) * params.quantization_db
    return p


def _one(p) -> float:
    """A float or a one-element array as a float (paper without noise stays a float throughout)."""
    return p if type(p) is float else float(np.ravel(p)[0])


class PowerMeter:
    """:func:`received_power` for one posture at a time.

    The plant node measures one sample per control period, where numpy's
    per-call overhead would dominate (docs/nodes.md, "Lockstep speed").  For
    the ``paper`` model the source's angles are computed once per direction
    (by :func:`direction_to_angles`) and :func:`paper_power` runs on floats; the dB patterns go through
    :func:`ideal_power` itself.  The receiver chain is :func:`receiver` in
    both cases, so the numbers are those of :func:`received_power` (a test
    checks it over random postures, models and beacon levels).
    """

    def __init__(self, params: PowerParams) -> None:
        self.params = params
        self._dir: np.ndarray | None = None
        self._angles: tuple[float, float] | None = None

    def set_source(self, direction: np.ndarray) -> None:
        """The source's unit direction (base frame)."""
        self._dir = np.array(direction, dtype=float)
        a = direction_to_angles(self._dir)
        self._angles = (float(a[0]), float(a[1]))

    def measure(self, th1: float, th2: float, rng: np.random.Generator | None = None,
                beacon_db: float = 0.0) -> float:
        """``received_power(params, [[th1, th2]], direction, rng, beacon_db)[0]``."""
        return self.read(self.detected(th1, th2, beacon_db), rng)

    def read(self, y: float, rng: np.random.Generator | None = None) -> float:
        """:func:`read` of one detected value, as a float."""
        return _one(read(self.params, y, rng))

    def detected(self, th1: float, th2: float, beacon_db: float = 0.0) -> float:
        """The detector's input at (th1, th2): :func:`detect` of the pattern (no noise yet)."""
        if self._dir is None:
            raise ConfigError('PowerMeter.measure needs the source direction first (set_source)')
        prm = self.params
        if prm.model == 'paper':
            p = paper_power(prm, th1, th2, *self._angles)
        else:
            p = ideal_power(prm, np.array([[th1, th2]]), self._dir)
        return _one(detect(prm, p, beacon_db))


def cost(params: PowerParams, theta: np.ndarray, source_direction: np.ndarray, p0: float) -> np.ndarray:
    """Noise-free cost ``h = p0 − p(θ)`` the controller minimises."""
    return p0 - ideal_power(params, theta, source_direction)
