"""Baseline pointing controllers to compare the symmetric-product ES law against.

All need encoder angles (``needs_angles = True``): they command an angle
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
``CernmlES``  a peer's ES: Scheinker's bounded ES from the
    ``cernml-extremum-seeking`` library (``ExtremumSeeker.calc_next_step``):
    every ``step_period`` s the power averaged over the period goes in as the
    cost h = p0 − p and the library's next parameters come out as the joint
    setpoint; optionally its ``AdaptiveAmplitude`` shrinks the dither as h
    nears its on-boresight value (docs/results.md).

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


@dataclass(frozen=True)
class CernmlESParams:
    """Settings of :class:`CernmlES`: the library's ``gain`` (phase per cost unit) and
    ``oscillation_size`` (setpoint dither amplitude, rad), the time one library step takes."""
    gain: float = 5.0             # rad of dither phase per unit of h (library: positive minimises h)
    amplitude: float = 0.1        # rad: the library's oscillation_size
    step_period: float = 0.2      # s per library step (the PD settles on each setpoint in between)
    sampling: int = 10            # library oscillation_sampling: steps per period of the fastest dither
    p0: float = 1.0               # h = p0 − p (the ES law's p0)
    cost_target: float = 0.0      # h on boresight for AdaptiveAmplitude (0: fixed amplitude)
    amplitude_min: float = 0.2    # adaptive: the dither near the target, a fraction of ``amplitude``
    midpoint: float = 0.3         # adaptive: cost error of the sigmoid's 50 % point (units of h)
    sensitivity: float = 7.0      # adaptive: steepness of the sigmoid (1 / units of h)
    pd: PDParams = PDParams()

    def __post_init__(self) -> None:
        for name in ('gain', 'amplitude', 'step_period', 'midpoint', 'sensitivity'):
            _positive(name, getattr(self, name))
        _positive('cost_target', self.cost_target, allow_zero=True)
        if not np.isfinite(self.p0):
            raise ConfigError(f'p0 must be a finite number, got {self.p0!r}')
        if not (0.0 <= self.amplitude_min <= 1.0):
            raise ConfigError(f'amplitude_min must be in [0, 1], got {self.amplitude_min!r}')
        if int(self.sampling) != self.sampling or self.sampling < 2:
            raise ConfigError(f'sampling must be an integer >= 2, got {self.sampling!r}')


class CernmlES:
    """``cernml.extremum_seeking.ExtremumSeeker`` on the joint setpoints, one library state per
    trajectory; PD inner loop on the encoders (as :class:`ClassicalES`)."""

    needs_angles = True
    name = 'cernml_es'

    def __init__(self, params: CernmlESParams | None = None) -> None:
        try:
            from cernml.extremum_seeking import AdaptiveAmplitude, ExtremumSeeker
        except ImportError as exc:           # an optional dependency (GPL/EUPL), see docs/results.md
            raise ConfigError('controller cernml_es needs the package cernml-extremum-seeking '
                              '(pip install cernml-extremum-seeking==4.2.1)') from exc
        self.params = prm = params or CernmlESParams()
        adaptive = None
        if prm.cost_target > 0:
            adaptive = AdaptiveAmplitude(cost_target=prm.cost_target, amplitude_min=prm.amplitude_min,
                                         amplitude_max=1.0, midpoint=prm.midpoint, sensitivity=prm.sensitivity)
        self.seeker = ExtremumSeeker(gain=prm.gain, oscillation_size=prm.amplitude,
                                     oscillation_sampling=int(prm.sampling), adaptive_amplitude=adaptive)
        self.setpoint: np.ndarray | None = None
        self._steps: list | None = None       # the library's Step per trajectory (None before the first)
        self.t_step = 0.0

    def step(self, t: float, power, theta=None, theta_dot=None) -> np.ndarray:
        prm = self.params
        p = np.asarray(power, dtype=float)
        theta = np.asarray(theta, dtype=float)
        if self.setpoint is None:                 # start from where the encoders say we are
            self.setpoint = theta.copy()
            self._acc, self._n, self.t_step = np.zeros_like(p), 0, t
        self._acc = self._acc + p
        self._n += 1
        if t - self.t_step >= prm.step_period - 1e-9:
            cost = np.atleast_1d(prm.p0 - self._acc / self._n)
            flat = np.atleast_2d(self.setpoint)
            if self._steps is None:
                self._steps = [self.seeker.calc_next_step(x, cost=c) for x, c in zip(flat, cost)]
            else:
                self._steps = [self.seeker.calc_next_step(s, cost=c) for s, c in zip(self._steps, cost)]
            self.setpoint = np.stack([s.params for s in self._steps]).reshape(self.setpoint.shape)
            self._acc, self._n, self.t_step = np.zeros_like(p), 0, t
        return pd_torque(prm.pd, self.setpoint, theta, np.asarray(theta_dot, dtype=float))

    @property
    def amplitude(self) -> np.ndarray | None:
        """The library's current amplitude factor per trajectory (adaptive: in [amplitude_min, 1])."""
        return None if self._steps is None else np.array([s.amplitude for s in self._steps])


BASELINES = ('classical_es', 'step_track', 'cernml_es')


#: cernml_es per scenario (docs/results.md, "cernml_es"): (gain, amplitude), picked from a 3 × 3 grid by
#: antenna_es.baseline_tuning; paper units: rad and 1/paper unit; dB patterns: θ3dB and 1/dB.  A
#: scenario not listed takes its pattern's row ('paper' or 'depoint').
CERNML_TUNED = {
    'paper': (30.0, 0.1),
    'depoint': (3.0, 0.2),
    'leo_pass': (10.0, 0.2),
}


#: paper units: the adaptive amplitude's 50 % point, h − h(θd) = ½ |θ − θd|² at 0.1 rad
PAPER_MIDPOINT = 0.005


def cernml_tuning(scenario: str, power_model: str, beamwidth: float | None, p0: float,
                  peak: float | None) -> dict:
    """CernmlESParams fields for a scenario: its tuned gain and amplitude (CERNML_TUNED, scaled by
    θ3dB for dB patterns), the ES law's p0, and the adaptive amplitude's target p0 − ``peak``
    (the expected on-boresight power; None: a fixed amplitude)."""
    db = power_model != 'paper' and beamwidth is not None
    gain, amplitude = CERNML_TUNED.get(scenario, CERNML_TUNED['depoint' if db else 'paper'])
    out = {'gain': gain, 'amplitude': amplitude * (float(beamwidth) if db else 1.0), 'p0': float(p0)}
    if peak is not None:
        out['cost_target'] = float(p0) - float(peak)
    if not db:                     # the library's sigmoid is for dB-sized errors: its 50 % point here at
        out.update(midpoint=PAPER_MIDPOINT, sensitivity=7.0 * 0.3 / PAPER_MIDPOINT)   # |θ − θd| = 0.1 rad
    return out


def cernml_for_scenario(scn) -> dict:
    """:func:`cernml_tuning` for a :class:`antenna_es.core.scenario.Scenario`: its name, pattern,
    p0, and the on-boresight power as the adaptive target (paper units: p_ref − offset)."""
    pw = scn.power
    peak = pw.p_ref - pw.offset if pw.model == 'paper' else pw.peak_dbm
    return cernml_tuning(scn.name, pw.model, pw.beamwidth, scn.es.p0, peak)


def make_baseline(name: str, power_model: str = 'paper', beamwidth: float | None = None,
                  cernml: dict | None = None):
    """A baseline controller scaled to the received-power pattern.

    Paper units: the defaults (tuned on the paper scenario).  dB patterns:
    steps of 15 % θ3dB (step-track) and a classical dither of 0.1 θ3dB with its
    gain rescaled so the averaged time constant k a/2 ∇p matches the paper
    tuning (∇p of the gaussian pattern ∝ 24/θ3dB²).  ``cernml``: the
    :class:`CernmlESParams` fields of ``cernml_es`` (:func:`cernml_tuning`; default:
    its pattern's tuning, p0 = 1, a fixed amplitude).
    """
    if name not in BASELINES:
        raise ConfigError(f'controller {name!r} is unknown; allowed: es, {", ".join(BASELINES)}')
    if name == 'cernml_es':
        fields = cernml if cernml is not None else cernml_tuning('', power_model, beamwidth, 1.0, None)
        return CernmlES(CernmlESParams(**fields))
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
