"""Baseline pointing controllers to compare the symmetric-product ES law against.

Both need encoder angles (``needs_angles = True``): they command an angle
setpoint and close a PD loop on the measured joint angles and rates, unlike
the paper's law, which measures only the received power.

``ClassicalES``  perturbation-based ES in the classical averaging form
    (Krstić & Wang 2000; the antenna-pointing comparison of Shore et al.
    2024): θref = θ̂ + a (sin ωt, cos ωt); the measured power is high-pass
    filtered (first order, cutoff ω_h), demodulated by the same sinusoids and
    integrated: θ̂̇ = k · hp(p) · (sin ωt, cos ωt), i.e. gradient ascent on p,
    with a slew limit on θ̂ (without it the estimate runs away from far-off
    starts, where the high-passed power is dominated by the antenna's own
    motion rather than by the dither).
``StepTrack``  the step-track (hill-climbing) of antenna control units:
    every ``dwell`` s compare the smoothed power with the last dwell's; keep
    stepping the current axis in the same direction while the power rises,
    otherwise reverse and shrink the step (down to ``min_step``); the axes
    alternate.  The default step is 15 % of θ3dB.

All work on a batch of trajectories (arrays with a leading batch axis).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from antenna_es.core.es_law import ESController
from antenna_es.errors import ConfigError


def _positive(name: str, value: float, allow_zero: bool = False) -> float:
    value = float(value)
    if not np.isfinite(value) or value < 0 or (value == 0 and not allow_zero):
        raise ConfigError(f'{name} must be a finite number {">=" if allow_zero else ">"} 0, got {value!r}')
    return value


@dataclass(frozen=True)
class PDParams:
    kp: float = 20.0      # N·m/rad
    kd: float = 4.0       # N·m·s/rad

    def __post_init__(self) -> None:
        _positive('kp', self.kp)
        _positive('kd', self.kd, allow_zero=True)


def pd_torque(pd: PDParams, theta_ref: np.ndarray, theta: np.ndarray, theta_dot: np.ndarray) -> np.ndarray:
    """Inner angle loop on the encoders: τ = kp (θref − θ) − kd θ̇."""
    return pd.kp * (theta_ref - theta) - pd.kd * theta_dot


@dataclass(frozen=True)
class ClassicalESParams:
    amplitude: float = 0.05       # rad, setpoint dither
    frequency: float = 4.0        # rad/s, dither ω
    hp_cutoff: float = 1.0        # rad/s, high-pass corner ω_h
    gain: float = 10.0            # rad/s per power unit of the demodulated signal
    max_rate: float = 0.3         # rad/s: slew limit of the setpoint estimate θ̂
    pd: PDParams = PDParams()

    def __post_init__(self) -> None:
        for name in ('amplitude', 'frequency', 'hp_cutoff', 'gain', 'max_rate'):
            _positive(name, getattr(self, name))


class ClassicalES:
    """Dither on an angle setpoint, high-pass, demodulate, integrate; PD inner loop."""

    needs_angles = True
    name = 'classical_es'

    def __init__(self, params: ClassicalESParams | None = None) -> None:
        self.params = params or ClassicalESParams()
        self.theta_hat: np.ndarray | None = None
        self._hp_state: np.ndarray | None = None
        self.t_last: float | None = None

    def step(self, t: float, power, theta=None, theta_dot=None) -> np.ndarray:
        prm = self.params
        p = np.asarray(power, dtype=float)
        theta = np.asarray(theta, dtype=float)
        if self.theta_hat is None:
            self.theta_hat = theta.copy()            # start from where the encoders say we are
            self._hp_state = p.copy()
        dt = 0.0 if self.t_last is None else t - self.t_last
        self.t_last = t
        # first-order high-pass: η̇ = ω_h (p − η), hp = p − η (exact discretisation)
        self._hp_state = self._hp_state + (1.0 - np.exp(-prm.hp_cutoff * dt)) * (p - self._hp_state)
        hp = p - self._hp_state
        demod = np.stack([np.sin(prm.frequency * t), np.cos(prm.frequency * t)])
        rate = np.clip(prm.gain * hp[..., None] * demod, -prm.max_rate, prm.max_rate)
        self.theta_hat = self.theta_hat + dt * rate
        theta_ref = self.theta_hat + prm.amplitude * demod
        return pd_torque(prm.pd, theta_ref, theta, np.asarray(theta_dot, dtype=float))


@dataclass(frozen=True)
class StepTrackParams:
    step: float = 0.2             # rad, first step (dB scenarios: 15 % of θ3dB)
    min_step: float = 0.002       # rad
    shrink: float = 0.5           # step factor after a reversal
    dwell: float = 0.5            # s per step (settle + average)
    pd: PDParams = PDParams()

    def __post_init__(self) -> None:
        for name in ('step', 'min_step', 'dwell'):
            _positive(name, getattr(self, name))
        if not (0.0 < self.shrink < 1.0):
            raise ConfigError(f'shrink must be in (0, 1), got {self.shrink!r}')


class StepTrack:
    """Hill climbing on the setpoint, one axis at a time per trajectory; PD inner loop."""

    needs_angles = True
    name = 'step_track'

    def __init__(self, params: StepTrackParams | None = None) -> None:
        self.params = params or StepTrackParams()
        self.setpoint: np.ndarray | None = None
        self.t_dwell = 0.0

    def _start(self, t: float, p: np.ndarray, theta: np.ndarray) -> None:
        self.setpoint = theta.copy()
        self.t_dwell = t
        self._acc = np.zeros_like(p)
        self._n = 0
        self._last_mean = None
        self._axis = np.zeros(p.shape, dtype=int)
        self._dir = np.ones(p.shape + (2,))
        self._step = np.full(p.shape + (2,), self.params.step)

    def step(self, t: float, power, theta=None, theta_dot=None) -> np.ndarray:
        prm = self.params
        p = np.asarray(power, dtype=float)
        theta = np.asarray(theta, dtype=float)
        if self.setpoint is None:
            self._start(t, p, theta)
        if t - self.t_dwell >= 0.5 * prm.dwell:          # average the settled half of the dwell
            self._acc = self._acc + p
            self._n += 1
        if t - self.t_dwell >= prm.dwell and self._n:
            mean = self._acc / self._n
            if self._last_mean is not None:
                worse = mean < self._last_mean
                on_axis = (np.arange(2) == self._axis[..., None]) & worse[..., None]
                self._dir = np.where(on_axis, -self._dir, self._dir)
                self._step = np.where(on_axis, np.maximum(self._step * prm.shrink, prm.min_step), self._step)
                self._axis = np.where(worse, 1 - self._axis, self._axis)   # after a reversal, the other axis
            self._last_mean = mean
            move = (np.arange(2) == self._axis[..., None])
            self.setpoint = self.setpoint + move * self._dir * self._step
            self.t_dwell, self._acc, self._n = t, np.zeros_like(p), 0
        return pd_torque(prm.pd, self.setpoint, theta, np.asarray(theta_dot, dtype=float))


BASELINES = ('classical_es', 'step_track')


def make_baseline(name: str, power_model: str = 'paper', beamwidth: float | None = None):
    """A baseline controller scaled to the received-power pattern.

    Paper units: the defaults (tuned on the paper scenario).  dB patterns:
    steps of 15 % θ3dB (step-track) and a classical dither of 0.1 θ3dB with its
    gain rescaled so the averaged time constant k a/2 ∇p matches the paper
    tuning (∇p of the gaussian pattern ∝ 24/θ3dB²).
    """
    if name not in BASELINES:
        raise ConfigError(f'controller {name!r} is unknown; allowed: es, {", ".join(BASELINES)}')
    if power_model == 'paper' or beamwidth is None:
        classical, step = ClassicalESParams(), StepTrackParams()
    else:
        bw = float(beamwidth)
        classical = ClassicalESParams(amplitude=0.1 * bw, gain=10.0 * (0.05 / (0.1 * bw)) * bw ** 2 / 24.0,
                                      max_rate=0.3 * bw / 0.0255)
        step = StepTrackParams(step=0.15 * bw, min_step=0.01 * bw)
    return ClassicalES(classical) if name == 'classical_es' else StepTrack(step)


class BaselineLaw(ESController):
    """A baseline in the ES law's slot of :class:`antenna_es.core.controller.Controller`.

    The ES law's dither phase keeps running (so ``~/state`` and diagnostics
    read as for the ES law); the torque comes from ``baseline`` on the encoder
    reading ``joint_state(t) -> (theta, theta_dot)`` (None before the first:
    zero torque).
    """

    def __init__(self, params, baseline, joint_state) -> None:
        super().__init__(params)
        self.baseline = baseline
        self._joint_state = joint_state

    def step_one(self, t: float, power: float) -> tuple[float, float]:
        self.advance_to(t)
        theta, theta_dot = self._joint_state(t)
        if theta is None:
            return 0.0, 0.0
        tau = np.asarray(self.baseline.step(t, np.asarray(power, dtype=float), theta, theta_dot), dtype=float)
        return float(tau[0]), float(tau[1])
