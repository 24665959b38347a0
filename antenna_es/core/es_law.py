"""The extremum-seeking law of eq. (control) and its dithers.

    τi = (ki / ε) · ui(φ) · h,      φ̇ = 1/ε  (so φ = t/ε for constant ε)

The dither phase φ is *integrated* (``φ += Δt/ε``), so a change of ε at run
time changes the dither frequency from then on without a phase jump.  ``h =
p0 − p`` is the cost formed from the measured power; the law needs ``h > 0``
(paper Assumption 1): where it is not, the torque is zero and the sample is
counted as invalid.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np

from antenna_es.errors import ConfigError

_SQUARE_GAIN = float(np.sqrt(6.0) / np.pi)   # makes ∫U² = T/2 for the square pair (core._law)
#: kernel index of each registered pair (the branches of core._law._dither_pair)
DITHER_INDEX = {'sincos': 0, 'sincos2': 1, 'square': 2}


def _array_dither(kind: int) -> Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """The compiled pair ``kind`` mapped over an array of phases."""
    def u(phase):
        from antenna_es.core import _law
        ph = np.asarray(phase, dtype=float)
        out = np.empty((2, ph.size))
        _law._dither_many(kind, np.ascontiguousarray(ph.ravel()), out)
        return out[0].reshape(ph.shape), out[1].reshape(ph.shape)
    return u


@dataclass(frozen=True)
class Dither:
    """A T-periodic, zero-mean pair ``u(φ) = (u1(φ), u2(φ))``; ``u`` maps arrays of phases."""

    name: str
    period: float
    u: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]
    description: str


DITHERS: dict[str, Dither] = {
    d.name: d for d in (
        Dither('sincos', 2 * np.pi, _array_dither(0), 'u1 = cos φ, u2 = sin φ (paper Section 4)'),
        Dither('sincos2', np.pi, _array_dither(1), 'u1 = 2 cos 2φ, u2 = 2 sin 2φ (q = 2, scaled)'),
        Dither('square', 2 * np.pi, _array_dither(2),
               'u = (√6/π)(sgn cos φ, sgn sin φ): square waves, triangle antiderivatives'),
    )
}


def dither_orthogonality(dither: Dither, samples: int = 20000) -> np.ndarray:
    """``G_ij = (2/T) ∫₀ᵀ U_i U_j dτ`` with ``U`` the zero-mean antiderivatives.

    The paper's condition holds when ``G`` is the 2×2 identity (and ``u`` has
    zero mean).  Computed by the midpoint rule and a cumulative sum.
    """
    ds = dither.period / samples
    s = (np.arange(samples) + 0.5) * ds
    u1, u2 = dither.u(s)
    big_u = np.cumsum(np.stack([u1, u2]), axis=1) * ds
    big_u -= big_u.mean(axis=1, keepdims=True)
    return (2.0 / dither.period) * (big_u @ big_u.T) * ds


def dither_antiderivative(dither: Dither, phase, samples: int = 8192) -> np.ndarray:
    """Zero-mean antiderivatives ``(U1(φ), U2(φ))`` of the dither, shape ``(2, ...)``.

    Trapezoidal cumulative integral over one period, mean removed, periodic
    linear interpolation (error ~1e-7 for the smooth pairs).
    """
    grid = np.linspace(0.0, dither.period, samples + 1)
    u = np.stack(dither.u(grid))
    big_u = np.concatenate([np.zeros((2, 1)), np.cumsum(0.5 * (u[:, 1:] + u[:, :-1]), axis=1)
                            * (grid[1] - grid[0])], axis=1)
    big_u -= np.trapezoid(big_u, grid, axis=1)[:, None] / dither.period
    wrapped = np.mod(np.asarray(phase, dtype=float), dither.period)
    return np.stack([np.interp(wrapped, grid, big_u[i]) for i in range(2)])


@dataclass(frozen=True)
class ESParams:
    """Gains and settings of the ES law (paper Section 4 by default).

    ``max_torque``: per-joint saturation |τi| ≤ max_torque[i], N·m (inf: none).
    ``p_min``: signal-lost gate: a sample below it (a dropout at the receiver's
    noise floor) is replaced by the last valid cost, so the dither keeps its
    normal amplitude while, h being constant in θ, the averaged drive is
    ~0 and the dish holds its pointing (−inf: no gate).  Counted as invalid.
    The gate bounds the cost: h ≤ p0 − p_min, so |τi| ≤ (ki/ε)(p0 − p_min) max|ui|.
    ``fade_time``: s, with the gate: the drive (a gain g in [0, 1] on the torque)
    fades out linearly over this time while the samples are below ``p_min`` and
    back in once they are not; it fades in from 0 at start-up.  Off the beam
    the law then stops, adiabatically, so the dither's velocity does not
    coast the dish away (docs/offbeam.md).  0: no fade (g = 1).
    """

    k1: float = 0.2
    k2: float = 0.1
    epsilon: float = 0.01
    p0: float = 1.0
    dither: str = 'sincos'
    max_torque: tuple[float, float] = (np.inf, np.inf)
    p_min: float = -np.inf
    fade_time: float = 0.0
    extra: dict = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self) -> None:
        for name in ('k1', 'k2', 'epsilon', 'p0', 'p_min', 'fade_time'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
                raise ConfigError(f'{name} must be a number, got {value!r}')
        for name in ('k1', 'k2'):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0.0):
                raise ConfigError(f'{name} must be a finite number >= 0, got {value!r}')
        if not (np.isfinite(self.epsilon) and self.epsilon > 0.0):
            raise ConfigError(f'epsilon must be a finite number > 0, got {self.epsilon!r}')
        if not np.isfinite(self.p0):
            raise ConfigError(f'p0 must be finite, got {self.p0!r}')
        if np.isnan(self.p_min) or self.p_min == np.inf or self.p_min >= self.p0:
            raise ConfigError(f'p_min must be below p0 ({self.p0}) or -inf, got {self.p_min!r}')
        if not (np.isfinite(self.fade_time) and self.fade_time >= 0.0):
            raise ConfigError(f'fade_time must be a finite number of seconds >= 0 (0: no fade), got {self.fade_time!r}')
        if self.fade_time > 0.0 and self.p_min == -np.inf:
            raise ConfigError(f'fade_time ({self.fade_time:g} s) needs p_min, the power below which the drive '
                              'fades (a few dB above the receiver\'s floor); set p_min or fade_time 0')
        if self.dither not in DITHERS:
            raise ConfigError(f'dither {self.dither!r} is unknown; allowed: {", ".join(DITHERS)}')
        mt = tuple(float(v) for v in np.broadcast_to(np.asarray(self.max_torque, dtype=float), (2,)))
        if not all(v > 0 and not np.isnan(v) for v in mt):
            raise ConfigError(f'max_torque must be > 0 (inf for none), got {self.max_torque!r}')
        object.__setattr__(self, 'max_torque', mt)

    @property
    def gains(self) -> np.ndarray:
        return np.array([self.k1, self.k2])


# One float64 array holds the law's state, its parameters and, from _HOLD on, two slots per
# sample: the last valid cost (the p_min gate; 0 before one) and the drive gain g (the fade),
# so a step is one compiled call (core._law) with one array.
_PHASE, _T_LAST, _INVALID, _LOST, _SATURATED = range(5)
_K1, _K2, _EPS, _P0, _P_MIN, _M1, _M2, _DITHER, _FADE_RATE = range(5, 14)
_HOLD = 14


class ESController:
    """Explicit-state ES law: ``step(t, p) -> τ``, one compiled kernel for one sample or a batch.

    State: the dither phase φ (rad of the dither's own argument), the time of
    the last step and, per sample, the last valid cost (``p_min`` gate) and the
    drive gain (``fade_time``).  A batch shares the phase: every member sees
    the same dither.
    """

    def __init__(self, params: ESParams | None = None, phase: float = 0.0) -> None:
        from antenna_es.core import _law  # numba: loaded with the first law, not with the params
        self._k = _law
        self._one = _law._law_one
        params = params or ESParams()
        self._s = np.zeros(_HOLD)
        self._s[_PHASE], self._s[_T_LAST] = float(phase), math.nan
        self._set_params(params)
        self._holds(1)

    def _set_params(self, params: ESParams) -> None:
        self._params = params
        rate = 1.0 / params.fade_time if params.fade_time > 0.0 else 0.0
        self._s[_K1:_HOLD] = (params.k1, params.k2, params.epsilon, params.p0, params.p_min, *params.max_torque,
                              DITHER_INDEX[params.dither], rate)
        if rate == 0.0:
            self._s[_HOLD + 1::2] = 1.0          # no fade: full drive (and a fade set later starts from it)

    @property
    def params(self) -> ESParams:
        return self._params

    def update(self, **changes) -> ESParams:
        """Change parameters (validated as a whole); the phase is kept."""
        self._set_params(replace(self._params, **changes))
        return self._params

    @property
    def phase(self) -> float:
        return float(self._s[_PHASE])

    @property
    def t_last(self) -> float | None:
        """Time of the last step (or phase advance), s; None before the first."""
        t = float(self._s[_T_LAST])
        return None if math.isnan(t) else t

    @t_last.setter
    def t_last(self, t: float | None) -> None:
        self._s[_T_LAST] = math.nan if t is None else float(t)

    @property
    def invalid_samples(self) -> int:
        """Samples with h <= 0 (or lost at the gate): zero torque."""
        return int(self._s[_INVALID])

    @property
    def lost_samples(self) -> int:
        return int(self._s[_LOST])

    @property
    def saturated_steps(self) -> int:
        return int(self._s[_SATURATED])

    @property
    def drive_gain(self) -> np.ndarray:
        """The fade's drive gain g in [0, 1] per sample of the last step (1: full drive)."""
        return self._s[_HOLD + 1::2].copy()

    def advance_to(self, t: float) -> None:
        """Integrate the dither phase to time ``t`` without a law step (disabled, no sample)."""
        self._k._advance(self._s, float(t))

    def dither(self) -> np.ndarray:
        """Current dither value ``u(φ)``, shape (2,)."""
        return np.array(self.dither_one())

    def dither_one(self) -> tuple[float, float]:
        """:meth:`dither` as two floats."""
        return self._k._dither_pair(int(self._s[_DITHER]), self._s[_PHASE])

    def warm_up(self) -> None:
        """Load (or compile) the kernels now, on a scratch copy: not at the first sample of a run."""
        scratch = ESController(self._params)
        scratch.step(0.0, np.zeros(1))
        scratch.step_one(0.0, 0.0)
        scratch.dither_one()

    def _holds(self, n: int) -> None:
        if self._s.size != _HOLD + 2 * n:           # another batch size: fresh holds; the drive fades in
            slots = np.zeros((n, 2))
            slots[:, 1] = 0.0 if self._params.fade_time > 0.0 else 1.0
            self._s = np.concatenate([self._s[:_HOLD], slots.ravel()])

    def step(self, t: float, power) -> np.ndarray:
        """Advance the phase to time ``t`` (s) and return the torque for ``power``: (2,) for one
        sample, ``(..., 2)`` for an array of them (a view of the kernel's component-major result)."""
        power = np.asarray(power, dtype=float)
        flat = np.ascontiguousarray(power.ravel())
        self._holds(flat.size)
        tau = np.empty((2, flat.size))
        self._k._law_step(float(t), flat, tau, self._s)
        return np.moveaxis(tau.reshape((2,) + power.shape), 0, -1)

    def step_one(self, t: float, power: float) -> tuple[float, float]:
        """:meth:`step` for one sample as two floats (the node's per-sample call)."""
        if self._s.size != _HOLD + 2:
            self._holds(1)
        return self._one(t, power, self._s)
