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

_SQUARE_GAIN = float(np.sqrt(6.0) / np.pi)   # makes ∫U² = T/2 for the square pair


@dataclass(frozen=True)
class Dither:
    """A T-periodic, zero-mean pair ``u(φ) = (u1(φ), u2(φ))``."""

    name: str
    period: float
    u: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]
    description: str


def _sincos(phase):
    return np.cos(phase), np.sin(phase)


def _sincos2(phase):
    return 2.0 * np.cos(2.0 * phase), 2.0 * np.sin(2.0 * phase)


def _square(phase):
    return _SQUARE_GAIN * np.sign(np.cos(phase)), _SQUARE_GAIN * np.sign(np.sin(phase))


DITHERS: dict[str, Dither] = {
    d.name: d for d in (
        Dither('sincos', 2 * np.pi, _sincos, 'u1 = cos φ, u2 = sin φ (paper Section 4)'),
        Dither('sincos2', np.pi, _sincos2, 'u1 = 2 cos 2φ, u2 = 2 sin 2φ (q = 2, scaled)'),
        Dither('square', 2 * np.pi, _square,
               'u = (√6/π)(sgn cos φ, sgn sin φ): square waves, triangle antiderivatives'),
    )
}


def _sign(v: float) -> float:
    return float((v > 0.0) - (v < 0.0))


#: Each dither in plain float arithmetic (the node's per-sample path; math's cos/sin give
#: numpy's results bit for bit here, a test checks the pairs against DITHERS).
SCALAR_DITHERS: dict[str, Callable[[float], tuple[float, float]]] = {
    'sincos': lambda ph: (math.cos(ph), math.sin(ph)),
    'sincos2': lambda ph: (2.0 * math.cos(2.0 * ph), 2.0 * math.sin(2.0 * ph)),
    'square': lambda ph: (_SQUARE_GAIN * _sign(math.cos(ph)), _SQUARE_GAIN * _sign(math.sin(ph))),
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
    """

    k1: float = 0.2
    k2: float = 0.1
    epsilon: float = 0.01
    p0: float = 1.0
    dither: str = 'sincos'
    max_torque: tuple[float, float] = (np.inf, np.inf)
    p_min: float = -np.inf
    extra: dict = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self) -> None:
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
        if self.dither not in DITHERS:
            raise ConfigError(f'dither {self.dither!r} is unknown; allowed: {", ".join(DITHERS)}')
        mt = tuple(float(v) for v in np.broadcast_to(np.asarray(self.max_torque, dtype=float), (2,)))
        if not all(v > 0 and not np.isnan(v) for v in mt):
            raise ConfigError(f'max_torque must be > 0 (inf for none), got {self.max_torque!r}')
        object.__setattr__(self, 'max_torque', mt)

    @property
    def gains(self) -> np.ndarray:
        return np.array([self.k1, self.k2])


class ESController:
    """Explicit-state ES law: ``step(t, p) -> τ``.

    State: the dither phase φ (rad of the dither's own argument) and the time
    of the last step.  Works on scalars or on a batch of power samples (the
    phase is shared: every batch member sees the same dither).
    """

    def __init__(self, params: ESParams | None = None, phase: float = 0.0) -> None:
        self._params = params or ESParams()
        self.phase = float(phase)
        self.t_last: float | None = None
        self.invalid_samples = 0
        self.lost_samples = 0
        self.saturated_steps = 0
        self._h_hold = None

    @property
    def params(self) -> ESParams:
        return self._params

    def update(self, **changes) -> ESParams:
        """Change parameters (validated as a whole); the phase is kept."""
        self._params = replace(self._params, **changes)
        return self._params

    def advance(self, dt: float) -> None:
        """Integrate the dither phase over ``dt`` s at the current ε."""
        self.phase += dt / self._params.epsilon

    def dither(self) -> np.ndarray:
        """Current dither value ``u(φ)``, shape (2,)."""
        u1, u2 = DITHERS[self._params.dither].u(self.phase)
        return np.array([u1, u2], dtype=float)

    def dither_one(self) -> tuple[float, float]:
        """:meth:`dither` as two floats."""
        return SCALAR_DITHERS[self._params.dither](self.phase)

    def torque(self, power) -> tuple[np.ndarray, np.ndarray]:
        """``(τ, h)`` for measured power(s) at the current phase; τ has shape ``(..., 2)``."""
        prm = self._params
        power = np.asarray(power, dtype=float)
        h = prm.p0 - power
        u = self.dither()
        gated = prm.p_min > -np.inf
        if gated:                                   # signal-lost gate: hold the last valid h
            lost = power < prm.p_min
            if np.any(lost):
                held = np.zeros_like(h) if self._h_hold is None else np.broadcast_to(self._h_hold, h.shape)
                self.lost_samples += int(np.count_nonzero(lost))
                h = np.where(lost, held, h)
        valid = h > 0.0
        if gated and np.any(valid & ~lost):
            base = h if self._h_hold is None else np.where(valid & ~lost, h, self._h_hold)
            self._h_hold = np.array(base, dtype=float)
        scale = np.where(valid, h, 0.0)
        scale /= prm.epsilon
        # τ[..., j] = scale · (k_j u_j), built as (2, ...) and viewed as (..., 2): multiplying over the
        # batch axis, not broadcasting into a length-2 inner axis, is about 5x faster at 10 000
        # postures (the same products, so the same numbers); core.loop then hands the (2, B)
        # memory to the RK4 kernel without a copy
        tau = np.moveaxis(np.multiply.outer(prm.gains * u, scale), 0, -1)
        n_invalid = valid.size - int(np.count_nonzero(valid))
        if gated:
            n_invalid = int(np.count_nonzero(~valid | lost))
        self.invalid_samples += n_invalid
        limit = np.asarray(prm.max_torque)
        if np.isfinite(limit).any() and np.any(np.abs(tau) > limit):
            self.saturated_steps += 1
            tau = np.clip(tau, -limit, limit)
        return tau, h

    def step(self, t: float, power) -> np.ndarray:
        """Advance the phase to time ``t`` (s) and return the torque for ``power``."""
        if self.t_last is not None:
            self.advance(t - self.t_last)
        self.t_last = t
        return self.torque(power)[0]

    def step_one(self, t: float, power: float) -> tuple[float, float]:
        """:meth:`step` for one power sample in float arithmetic: ``(τ1, τ2)``.

        Same phase, gates, counters and saturation as :meth:`step` (which costs
        about 30 µs of numpy overhead per scalar call, a tenth of a lockstep
        period); a test checks the two against each other.
        """
        if self.t_last is not None:
            self.advance(t - self.t_last)
        self.t_last = t
        prm = self._params
        power = float(power)
        h = prm.p0 - power
        u1, u2 = SCALAR_DITHERS[prm.dither](self.phase)
        gated = prm.p_min > -math.inf
        lost = gated and power < prm.p_min
        if lost:                                     # signal-lost gate: hold the last valid h
            h = 0.0 if self._h_hold is None else float(self._h_hold)
            self.lost_samples += 1
        valid = h > 0.0
        if gated and valid and not lost:
            self._h_hold = np.array(h, dtype=float)
        if not valid or lost:                        # (lost is False without the gate)
            self.invalid_samples += 1
        scale = (h if valid else 0.0) / prm.epsilon
        tau1 = scale * (prm.k1 * u1)
        tau2 = scale * (prm.k2 * u2)
        m1, m2 = prm.max_torque
        if (math.isfinite(m1) or math.isfinite(m2)) and (abs(tau1) > m1 or abs(tau2) > m2):
            self.saturated_steps += 1
            tau1 = min(max(tau1, -m1), m1)
            tau2 = min(max(tau2, -m2), m2)
        return tau1, tau2
