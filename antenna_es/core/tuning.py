"""Gains of the ES law from a scenario: ε, k1, k2 (and p0), what they are predicted to give, and the check.

The method behind ``antenna-es tune`` (docs/scenarios.md, "Tuning with antenna-es tune"):

1. Operating point (:func:`operating_point`): the source's angles θ*, the cost h* = p0 − p there
   and its Hessian H, the gimbal's joint-space inertia m and damping d at θ*.  p0 is kept unless
   h* is too small for the noise (dB patterns: then p0 = peak + h0).
2. Stiffness from damping ratios: near θ* each joint of the averaged system (core.averaged) is
   m ë + d ė + K e = 0 with K linear in (k1², k2²).  A damping ratio ζj sets Kj = dj² / (4 mj ζj²).
   No gain beats the decay rate d/(2m) of the gimbal itself: the averaged law adds stiffness only.
3. ε: the smallest predicted steady loss (dither ripple grows as ε², noise jitter as 1/ε²), raised
   where needed to the torque and torque-rate limits, to enough samples per dither period and to
   the required latency margin (core.latency); the dither must stay fast against the loop
   (ε ω ≤ AVERAGING).
4. Over a grid of (ζ1, ζ2), the best few by the undelayed prediction get the latency model and
   the delayed averaged system (convergence time from the check postures); those that then meet
   every limit are simulated in closed loop (core.loop) from the same postures until one passes:
   the simulation decides.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np

from antenna_es.core import averaged as av
from antenna_es.core import latency
from antenna_es.core.beacon import BeaconParams
from antenna_es.core.es_law import DITHERS, ESParams, dither_antiderivative
from antenna_es.core.plant import derivative, initial_state, jacobian
from antenna_es.core.power import detect, ideal_power
from antenna_es.core.scenario import Scenario
from antenna_es.core.source import SourceParams
from antenna_es.errors import AntennaEsError

__all__ = ['Candidate', 'Check', 'Limits', 'NoTuning', 'OperatingPoint', 'TuneResult', 'check_postures',
           'closed_loop_check', 'operating_point', 'report_lines', 'scenario_mapping', 'summary_lines', 'tune']

ZETA1 = (0.5, 0.7, 0.9, 1.2)          # damping ratios tried on θ1
ZETA2_RATIO = (1.0, 1.7, 3.0)         # ζ2 / ζ1 tried (a softer θ2 shrinks the C(ω)ω offset ∝ (k2/k1)²)
AVERAGING = 0.25                      # ε ω ≤ this at every check posture (ω: local natural frequency)
REPORTS_PER_PERIOD = 10.0             # receiver reports per dither period, at least
SAMPLES_PER_PERIOD = 20.0             # control samples per dither period, at least
H0_DB = 3.0                           # dB patterns: smallest h* = p0 − peak
NOISE_SIGMAS = 4.0                    # noise steps counted in torque-rate peaks
SETTLE_S = 10.0                       # closed-loop check: steady figures over the last SETTLE_S
SHAPED = 0.01                         # a limit may shape at most this share of the checked ticks
CHECKS = 3                            # candidates simulated at most
LATENCY_EVALS = 4                     # candidates given the (slower) latency model at most
SIG = 3                               # significant digits of k1, k2, ε (what is written is what is checked)


class NoTuning(AntennaEsError):
    """Not even a candidate tuning exists for the scenario (e.g. an undamped gimbal)."""


@dataclass(frozen=True)
class Limits:
    """What a tuning must meet.  Times in s, losses in dB, errors in rad, torques per joint."""

    converge_s: float = 30.0              # convergence (re-peak) time, worst check posture
    loss_db: float = 0.1                  # dB patterns: steady RMS pointing loss
    error_rad: float = 0.05               # paper pattern: steady RMS error |θ − θ*|
    band_db: float = 0.1                  # dB patterns: converged once the loss stays below this
    band_rad: float = 0.05                # paper pattern: converged once |θ − θ*| stays below this
    max_torque: tuple[float, float] = (math.inf, math.inf)          # N·m (default: the scenario's)
    max_torque_rate: tuple[float, float] = (math.inf, math.inf)     # N·m/s (the drive's slew)
    latency_margin: float = 2.0           # delay limit / effective delay, at least
    depoint_db: float = 2.0               # dB patterns: the check ring's depoint

    @property
    def horizon_s(self) -> float:
        """How long the averaged system is run for a convergence time."""
        return min(300.0, 2.0 * self.converge_s + 10.0)


@dataclass(frozen=True)
class OperatingPoint:
    theta_star: np.ndarray        # (2,) rad, the source's angles at t = 0
    direction: np.ndarray         # (3,) the source's unit vector
    p0: float                     # cost reference, power unit
    p0_chosen: bool               # p0 set by the tuning (the scenario's gave too small an h*)
    h_star: float                 # h at θ*, power unit
    hessian: np.ndarray           # (2, 2) of h at θ*, power unit / rad²
    mass: np.ndarray              # (2,) joint-space inertia at θ*, kg·m²
    damping: np.ndarray           # (2,) joint-space damping, N·m·s/rad
    noise: float                  # std of a reading (noise, quantisation), power unit
    report_rate: float            # independent readings per s (receiver reports, less drops)
    db: bool                      # a dB pattern (losses in dB) rather than paper units

    @property
    def decay_limit(self) -> np.ndarray:
        """d/(2m) per joint, 1/s: the fastest decay of the averaged loop on each joint."""
        return self.damping / (2.0 * self.mass)

    @property
    def metric(self) -> np.ndarray:
        """Weights of the joint errors in the pointing error: on the sky (dB) or in joint space."""
        return np.array([1.0, math.sin(self.theta_star[0]) ** 2]) if self.db else np.ones(2)


@dataclass(frozen=True)
class CheckPosture:
    name: str
    theta0: np.ndarray            # (2,) rad
    warm: bool                    # starts with the dither's steady oscillation at θ* (a re-peak)


@dataclass
class Candidate:
    """One gain set and what is predicted for it (power unit: dB or paper units)."""

    es: ESParams
    zeta: tuple[float, float]
    stiffness: np.ndarray                 # (2,) N·m/rad at the equilibrium
    natural_frequency: np.ndarray         # (2,) rad/s
    decay_rate: float                     # 1/s, slowest root of the linearised (delayed) averaged system
    converge_s: list[float | None]        # per check posture (None: not within the horizon)
    steady_offset: np.ndarray             # (2,) rad
    error_rms: float                      # rad (on the sky for dB patterns)
    loss_mean: float                      # power unit
    loss_rms: float                       # power unit
    torque_rms: np.ndarray                # (2,) N·m
    torque_peak: np.ndarray               # (2,) N·m
    torque_rate_peak: np.ndarray          # (2,) N·m/s
    reports_per_period: float
    averaging: float                      # ε ω at the stiffest check posture
    latency: object                       # core.latency.LatencyPrediction
    violations: list[str] = field(default_factory=list)
    excess: float = 0.0                   # Σ log(value / limit) over the violations

    @property
    def converge_max(self) -> float | None:
        return None if any(c is None for c in self.converge_s) else max(self.converge_s)


@dataclass
class Check:
    """The closed-loop batch of one candidate."""

    names: list[str]
    duration: float
    converge_s: list[float | None]        # per posture (None: not converged or diverged)
    steady: list[float | None]            # per posture: RMS loss (dB) or RMS error (rad) over the last SETTLE_S
    torque_rms: np.ndarray                # (2,) N·m, worst posture, steady
    torque_peak: np.ndarray               # (2,) N·m
    torque_rate_peak: np.ndarray          # (2,) N·m/s
    rate_shaped: float                    # share of ticks a max_torque_rate limit would shape
    saturated: float                      # share of ticks at max_torque
    failures: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.failures


@dataclass
class TuneResult:
    scenario: Scenario                    # the tuned scenario (the input's with the chosen law)
    op: OperatingPoint
    limits: Limits
    postures: list[CheckPosture]
    chosen: Candidate                     # the passing candidate, else the closest one
    check: Check | None
    tried: list[tuple[Candidate, Check]]
    judged: list[Candidate]               # the candidates given the latency model, in order
    candidates: int
    reasons: list[str]                    # why nothing passed (empty when ok)

    @property
    def ok(self) -> bool:
        return not self.reasons


def _round(x: float, digits: int = SIG) -> float:
    return float(f'{x:.{digits - 1}e}') if x else 0.0


# --- the operating point ---------------------------------------------------------------------
def cost_function(scn: Scenario, direction: np.ndarray, p0: float) -> Callable[[np.ndarray], np.ndarray]:
    """Noise-free cost h(θ) = p0 − detected power (pattern and noise floor)."""
    return lambda theta: p0 - detect(scn.power, ideal_power(scn.power, theta, direction))


def _joint_accel(plant, theta, theta_dot, tau) -> np.ndarray:
    x = initial_state(plant, theta, theta_dot)
    xd = derivative(plant, x, tau)
    return jacobian(theta) @ xd[2:5] if plant.model == 'paper' else xd[2:4]


def joint_dynamics(plant, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Joint-space inertia and damping matrices (2, 2) at rest at ``theta`` (from core.plant.derivative)."""
    zero, eye, v = np.zeros(2), np.eye(2), 1e-6
    resp = np.column_stack([_joint_accel(plant, theta, zero, e) for e in eye])
    mass = np.linalg.inv(resp)
    drag = np.column_stack([_joint_accel(plant, theta, v * e, zero) for e in eye]) / v
    return mass, -mass @ drag


def _hessian(cost, theta: np.ndarray, step: float) -> np.ndarray:
    out = np.empty((2, 2))
    for i in range(2):
        for j in range(2):
            ei, ej = np.eye(2)[i] * step, np.eye(2)[j] * step
            out[i, j] = (cost(theta + ei + ej) - cost(theta + ei - ej) - cost(theta - ei + ej)
                         + cost(theta - ei - ej)) / (4 * step * step)
    return out


def _scale(scn: Scenario) -> float:
    """Angle scale of the pattern, rad (finite-difference steps are a small part of it)."""
    return 1.0 if scn.power.model == 'paper' else float(scn.power.beamwidth)


def operating_point(scn: Scenario) -> OperatingPoint:
    direction = np.asarray(scn.source.direction_at(0.0), dtype=float)
    theta_star = np.asarray(scn.source.angles_at(0.0), dtype=float)
    db = scn.power.model != 'paper'
    peak = float(detect(scn.power, ideal_power(scn.power, theta_star, direction)))
    noise = math.sqrt(scn.power.noise_std ** 2 + scn.power.quantization_db ** 2 / 12.0)
    p0, chosen = float(scn.es.p0), False
    if db:
        h_min = max(H0_DB, 6.0 * noise + 3.0 * scn.beacon.fading_depth_db)
        if p0 - peak < h_min - 0.01:
            p0, chosen = math.ceil((peak + h_min) * 10.0) / 10.0, True
    cost = cost_function(scn, direction, p0)
    mass, damping = joint_dynamics(scn.plant, theta_star)
    rx = scn.receiver
    rate = rx.report_rate(scn.rate_hz) * (1.0 - rx.drop_probability)
    return OperatingPoint(theta_star, direction, p0, chosen, float(cost(theta_star)),
                          _hessian(cost, theta_star, 1e-3 * _scale(scn)), np.diag(mass).copy(),
                          np.diag(damping).copy(), noise, rate, db)


def check_postures(scn: Scenario, op: OperatingPoint, limits: Limits) -> list[CheckPosture]:
    """The scenario's named postures (started at rest, as ``simulate`` starts them) and, for dB
    patterns, the depoint ring: ±θ1 and ±θ2 at ``limits.depoint_db`` of loss, each started as a
    source step leaves the dish (moving with the dither's steady oscillation at the peak)."""
    out = [CheckPosture(name, np.asarray(th, dtype=float), False) for name, th in scn.postures.items()]
    if op.db:
        for j, axis in enumerate(('θ1', 'θ2')):
            delta = math.sqrt(2.0 * limits.depoint_db / op.hessian[j, j])
            for sign in (1.0, -1.0):
                theta0 = op.theta_star.copy()
                theta0[j] += sign * delta
                out.append(CheckPosture(f'{"+" if sign > 0 else "-"}{axis} {limits.depoint_db:g} dB', theta0, True))
    if not out:
        out.append(CheckPosture('initial', np.asarray(scn.initial_position, dtype=float), False))
    return out


# --- the averaged system near θ* ---------------------------------------------------------------
def _joint_force(plant, es, cost, theta) -> np.ndarray:
    force = av.averaged_force(plant, es, cost, theta, corrected=True)
    return jacobian(theta) @ force if plant.model == 'paper' else force


def stiffness(plant, es, cost, theta: np.ndarray, step: float) -> np.ndarray:
    """−∂Q/∂θ (2, 2) of the averaged joint force Q at ``theta``, N·m/rad."""
    cols = [(_joint_force(plant, es, cost, theta + step * e) - _joint_force(plant, es, cost, theta - step * e))
            / (2 * step) for e in np.eye(2)]
    return -np.column_stack(cols)


def _gains(scn: Scenario, op: OperatingPoint, cost, zeta: tuple[float, float]) -> tuple[float, float] | None:
    """(k1, k2) whose averaged stiffness gives damping ratios ``zeta`` at θ*; None if none does."""
    if np.any(op.damping <= 0):
        return None
    target = op.damping ** 2 / (4.0 * op.mass * np.asarray(zeta) ** 2)
    step = 1e-3 * _scale(scn)
    s1 = stiffness(scn.plant, replace(scn.es, k1=1.0, k2=0.0, p0=op.p0), cost, op.theta_star, step)
    s2 = stiffness(scn.plant, replace(scn.es, k1=0.0, k2=1.0, p0=op.p0), cost, op.theta_star, step)
    try:
        k_sq = np.linalg.solve(np.array([[s1[0, 0], s2[0, 0]], [s1[1, 1], s2[1, 1]]]), target)
    except np.linalg.LinAlgError:
        return None
    if not np.all(k_sq > 0):
        return None
    return _round(math.sqrt(k_sq[0])), _round(math.sqrt(k_sq[1]))


def _joint_rates(plant, theta, fields) -> np.ndarray:
    """Joint rates (2, 2) of the oscillation fields (columns: per unit U1, U2)."""
    return np.column_stack([jacobian(theta) @ f if plant.model == 'paper' else f for f in fields])


def _start(scn: Scenario, op: OperatingPoint, es: ESParams, cost, postures) -> tuple[np.ndarray, np.ndarray]:
    """Closed-loop start angles and joint rates (B, 2): at rest, or a warm re-peak start."""
    rates = _joint_rates(scn.plant, op.theta_star, av.oscillation_fields(scn.plant, es, cost, op.theta_star))
    warm = rates @ dither_antiderivative(DITHERS[es.dither], 0.0)
    theta0 = np.stack([p.theta0 for p in postures])
    return theta0, np.stack([warm if p.warm else np.zeros(2) for p in postures])


@dataclass(frozen=True)
class _DitherStats:
    rms: np.ndarray               # (2,) rms of u
    peak: np.ndarray              # (2,) max |u|
    cov_v: np.ndarray             # (2, 2) covariance of the second antiderivative V (θosc = ε Σ Vi ·)
    dither: object

    def step(self, dphi: float) -> np.ndarray:
        """max |u(φ + dφ) − u(φ)| per input: a control period's change."""
        grid = np.linspace(0.0, self.dither.period, 4096, endpoint=False)
        return np.abs(np.stack(self.dither.u(grid + dphi)) - np.stack(self.dither.u(grid))).max(axis=1)


def _dither_stats(name: str) -> _DitherStats:
    d = DITHERS[name]
    grid = np.linspace(0.0, d.period, 4096, endpoint=False)
    u = np.stack(d.u(grid))
    big_u = dither_antiderivative(d, grid)
    v = np.cumsum(big_u, axis=1) * (grid[1] - grid[0])
    v -= v.mean(axis=1, keepdims=True)
    return _DitherStats(np.sqrt((u ** 2).mean(axis=1)), np.abs(u).max(axis=1), v @ v.T / grid.size, d)


def _settle(t: np.ndarray, inside: np.ndarray) -> float | None:
    """First time after which ``inside`` holds to the end (None: not at the end)."""
    if not inside[-1]:
        return None
    out = np.flatnonzero(~inside)
    return 0.0 if out.size == 0 else float(t[out[-1] + 1])


# --- one gain set ----------------------------------------------------------------------------------
class _GainSet:
    """What does not depend on ε: stiffness, oscillation fields, the averaged runs from the check postures."""

    def __init__(self, scn, op, cost, postures, limits, zeta, gains, stats) -> None:
        self.scn, self.op, self.cost, self.zeta, self.postures, self.stats = scn, op, cost, zeta, postures, stats
        self.es = replace(scn.es, k1=gains[0], k2=gains[1], p0=op.p0, epsilon=1.0)
        step = 1e-3 * _scale(scn)
        self.k = stiffness(scn.plant, self.es, cost, op.theta_star, step)
        mass = np.diag(op.mass)
        lin = np.block([[np.zeros((2, 2)), np.eye(2)],
                        [-np.linalg.solve(mass, self.k), -np.diag(op.damping / op.mass)]])
        self.decay_rate = float(-np.linalg.eigvals(lin).real.max())
        self.omega = np.sqrt(np.maximum(np.diag(self.k) / op.mass, 0.0))
        local = [np.abs(np.linalg.eigvals(np.linalg.solve(mass, stiffness(scn.plant, self.es, cost, p.theta0, step))))
                 for p in postures]
        self.omega_max = float(np.sqrt(max([self.omega.max() ** 2, *[w.max() for w in local]])))
        self.rates = _joint_rates(scn.plant, op.theta_star, av.oscillation_fields(scn.plant, self.es, cost,
                                                                                   op.theta_star))
        self.x0 = av.averaged_initial_state(scn.plant, self.es, cost,
                                            initial_state(scn.plant, *_start(scn, op, self.es, cost, postures)))
        self.avg = self.averaged(limits, None)
        err = self.avg.theta - op.theta_star
        self.h_max = float(np.max(cost(self.avg.theta))) if np.all(np.isfinite(err)) else math.inf
        self.offset_avg = err[-1].mean(axis=0) if len(err) else np.zeros(2)

    def averaged(self, limits: Limits, correlation) -> av.AveragedResult:
        """The averaged system from the check postures (``correlation``: a delayed measurement's Γ)."""
        return av.simulate_averaged(self.scn.plant, self.es, self.cost, self.x0, limits.horizon_s, corrected=True,
                                    n_out=int(limits.horizon_s / 0.05) + 1, correlation=correlation, rtol=1e-6,
                                    atol=1e-9)

    def loss_terms(self, eps: float) -> tuple[np.ndarray, np.ndarray]:
        """Per-joint variance (rad²) of the dither ripple and of the noise jitter at ``eps``."""
        op, st = self.op, self.stats
        ripple = eps ** 2 * np.einsum('ji,ik,jk->j', self.rates, st.cov_v, self.rates)
        white = (self.es.gains / eps) ** 2 * st.rms ** 2 * op.noise ** 2 / op.report_rate   # torque noise, N²m²s
        return ripple, white / (2.0 * op.damping * np.maximum(np.diag(self.k), 1e-300))

    def epsilon(self, limits: Limits) -> float:
        """ε before the latency prediction (module docstring, step 3)."""
        scn, op, st = self.scn, self.op, self.stats
        period = st.dither.period
        lo = max(SAMPLES_PER_PERIOD / (scn.rate_hz * period),
                 REPORTS_PER_PERIOD / (scn.receiver.report_rate(scn.rate_hz) * period),
                 # a delay of a quarter dither period turns the gradient force sideways: never stable
                 limits.latency_margin * latency.effective_delay(scn.receiver, scn.rate_hz) / (0.25 * period))
        hi = max(lo, AVERAGING / max(self.omega_max, 1e-12))
        weight = 0.5 * np.diag(op.hessian) if op.db else op.metric
        ripple, noise = self.loss_terms(1.0)          # mean loss ≈ A ε² + B / ε²
        a, b = float(weight @ ripple), float(weight @ noise)
        eps = min(max((b / a) ** 0.25 if a > 0 and b > 0 else lo, lo), hi)
        k, h_top = self.es.gains, self.h_max + NOISE_SIGMAS * op.noise
        lim_t = np.minimum(np.asarray(limits.max_torque), np.asarray(scn.es.max_torque))
        eps = max(eps, float(np.max(k * st.peak * h_top / lim_t)))       # the torque peak falls as 1/ε
        for _ in range(40):                                              # and so does the rate peak
            if np.all(self.rate_peak(eps) <= np.asarray(limits.max_torque_rate)) or eps >= 10 * hi:
                break
            eps *= 1.1
        return _round(eps)

    def rate_peak(self, eps: float, h_top: float | None = None) -> np.ndarray:
        """Torque change per control period × rate, N·m/s: dither at the largest h, plus noise steps."""
        scn, op, st = self.scn, self.op, self.stats
        h_top = self.h_max + NOISE_SIGMAS * op.noise if h_top is None else h_top
        dstep = st.step(1.0 / (eps * scn.rate_hz))
        return scn.rate_hz * self.es.gains / eps * (h_top * dstep + st.peak * NOISE_SIGMAS * math.sqrt(2.0) * op.noise)


def _predict(gs: _GainSet, eps: float, limits: Limits, lat=None) -> Candidate:
    """The predictions at ``eps``; with ``lat`` (core.latency) its offset and the delayed averaged runs."""
    scn, op, st = gs.scn, gs.op, gs.stats
    es = replace(gs.es, epsilon=eps)
    k = es.gains
    if lat is None:
        avg = gs.avg
    else:                                    # the dither as the delayed, held measurement and the plant see it
        avg = gs.averaged(limits, latency.dither_correlation(scn.plant, es, scn.receiver, scn.rate_hz,
                                                             op.theta_star))
    err = avg.theta - op.theta_star
    offset = gs.offset_avg if lat is None else np.asarray(lat.steady_offset, dtype=float)
    if not np.all(np.isfinite(offset)):
        offset = err[-1].mean(axis=0) if len(err) else gs.offset_avg
    ripple, noise = gs.loss_terms(eps)
    var = ripple + noise
    a = 0.5 * np.diag(op.hessian)
    loss_mean = float(0.5 * offset @ op.hessian @ offset + a @ var)
    loss_var = float(np.sum(a ** 2 * (2 * var ** 2 + 4 * offset ** 2 * var)))
    error_rms = float(math.sqrt(op.metric @ (offset ** 2 + var)))
    # converged: the loss (error) of the averaged path, plus the steady fluctuation's mean and 2 σ, stays in the band
    conv: list[float | None] = []
    complete = len(avg.t) == int(limits.horizon_s / 0.05) + 1
    for b in range(len(gs.postures)):
        e = err[:, b]
        if not (complete and np.all(np.isfinite(e))):
            conv.append(None)
            continue
        if op.db:
            level = 0.5 * np.einsum('ti,ij,tj->t', e, op.hessian, e) + a @ var
            level += 2.0 * np.sqrt((e * np.diag(op.hessian)) ** 2 @ var + 2.0 * a ** 2 @ var ** 2)
            inside = level <= limits.band_db
        else:
            inside = np.sqrt((e ** 2).sum(axis=1)) + 2.0 * math.sqrt(var.sum()) <= limits.band_rad
        conv.append(_settle(avg.t, inside))
    h_max = float(np.max(gs.cost(avg.theta))) if complete and np.all(np.isfinite(err)) else gs.h_max
    h_top = max(h_max, gs.h_max) + NOISE_SIGMAS * op.noise
    period = st.dither.period * eps
    decay = gs.decay_rate if lat is None else float(lat.decay_rate)
    cand = Candidate(es, gs.zeta, np.diag(gs.k).copy(), gs.omega, decay, conv, offset, error_rms,
                     loss_mean, math.sqrt(loss_mean ** 2 + loss_var),
                     k / eps * st.rms * math.sqrt(op.h_star ** 2 + op.noise ** 2), k / eps * st.peak * h_top,
                     gs.rate_peak(eps, h_top), scn.receiver.report_rate(scn.rate_hz) * period, eps * gs.omega_max, lat)
    _judge(cand, gs, limits, period * scn.rate_hz)
    return cand


def _judge(c: Candidate, gs: _GainSet, limits: Limits, samples: float) -> None:
    """Fill ``violations`` (in words) and ``excess``."""
    op = gs.op

    def over(value: float, limit: float, text: str) -> None:
        if not value <= limit:
            c.violations.append(text)
            c.excess += math.log(value / limit) if math.isfinite(value) and limit > 0 else 50.0

    conv = c.converge_max
    if conv is None:
        c.violations.append(f'it does not converge within {limits.horizon_s:g} s from every check posture '
                            f'(limit {limits.converge_s:g} s)')
        c.excess += 5.0
    else:
        over(conv, limits.converge_s, f'convergence {conv:.1f} s > limit {limits.converge_s:g} s')
    if op.db:
        over(c.loss_rms, limits.loss_db, f'steady loss {c.loss_rms:.3g} dB RMS > limit {limits.loss_db:g} dB')
    else:
        over(c.error_rms, limits.error_rad, f'steady error {c.error_rms:.3g} rad RMS > limit {limits.error_rad:g} rad')
    lim_t = np.minimum(np.asarray(limits.max_torque), np.asarray(gs.scn.es.max_torque))
    for j in range(2):
        over(c.torque_peak[j], lim_t[j], f'torque peak {c.torque_peak[j]:.3g} N·m on joint {j + 1} > limit '
             f'{lim_t[j]:g} N·m')
        over(c.torque_rate_peak[j], limits.max_torque_rate[j], f'torque rate peak {c.torque_rate_peak[j]:.3g} N·m/s '
             f'on joint {j + 1} > limit {limits.max_torque_rate[j]:g} N·m/s')
    lat = c.latency
    if lat is not None and not lat.stable:
        c.violations.append(f'the delayed averaged loop is unstable (effective delay {lat.delay_s * 1e3:.0f} ms, '
                            f'{lat.delay_over_epsilon:.2f} ε)')
        c.excess += 5.0
    elif lat is not None and lat.margin < limits.latency_margin:
        c.violations.append(f'latency margin {lat.margin:.2f} < {limits.latency_margin:g} (effective delay '
                            f'{lat.delay_s * 1e3:.0f} ms, delay limit {lat.delay_limit_s * 1e3:.0f} ms)')
        c.excess += math.log(limits.latency_margin / max(lat.margin, 1e-9))
    if c.reports_per_period < REPORTS_PER_PERIOD:
        over(REPORTS_PER_PERIOD, c.reports_per_period, f'{c.reports_per_period:.1f} receiver reports per dither '
             f'period < {REPORTS_PER_PERIOD:g}')
    if samples < SAMPLES_PER_PERIOD:
        over(SAMPLES_PER_PERIOD, samples, f'{samples:.1f} control samples per dither period < {SAMPLES_PER_PERIOD:g}')
    over(c.averaging, AVERAGING, f'the dither is too slow for the loop: ε ω = {c.averaging:.2f} > {AVERAGING:g}')


def _with_latency(gs: _GainSet, eps: float, limits: Limits) -> Candidate:
    """The candidate at the first ε from ``eps`` up whose latency margin is met (a few steps)."""
    lat = _latency(gs.scn, replace(gs.es, epsilon=eps), gs.op.theta_star)
    for _ in range(3):                       # the delay limit grows about as ε: scale ε up to the margin
        if lat.stable and lat.margin >= limits.latency_margin:
            break
        ok = lat.stable and math.isfinite(lat.margin) and lat.margin > 0
        eps = _round(eps * (min(4.0, 1.05 * limits.latency_margin / lat.margin) if ok else 2.0))
        lat = _latency(gs.scn, replace(gs.es, epsilon=eps), gs.op.theta_star)
    return _predict(gs, eps, limits, lat)


def _latency(scn: Scenario, es: ESParams, theta_star: np.ndarray):
    """core.latency's prediction for the law ``es`` on scenario ``scn``: the one call."""
    return latency.predict(scn.plant, es, scn.power, scn.receiver, scn.rate_hz, theta_star)


# --- the closed-loop check ---------------------------------------------------------------------------
def closed_loop_check(scn: Scenario, op: OperatingPoint, postures: list[CheckPosture], limits: Limits,
                      duration: float, progress: Callable[[float], None] | None = None) -> Check:
    """Simulate the tuned law (``scn.es``) from every check posture with the source held at θ*
    (the scenario's beacon fading and dropouts left out) and judge it against ``limits``."""
    from antenna_es.core.loop import simulate
    es = scn.es
    cost = cost_function(scn, op.direction, es.p0)
    theta0, theta_dot0 = _start(scn, op, es, cost, postures)
    still = replace(scn, source=SourceParams(motion='static', direction=tuple(op.direction)), beacon=BeaconParams())
    res = simulate(still, theta0, theta_dot0, duration=duration, record_every=1, progress=progress)
    t = res.t
    late = t >= t[-1] - SETTLE_S
    names = [p.name for p in postures]
    conv: list[float | None] = []
    steady: list[float | None] = []
    failures: list[str] = []
    peak = float(detect(scn.power, ideal_power(scn.power, op.theta_star, op.direction)))
    for b, name in enumerate(names):
        th = res.theta[:, b]
        if not np.all(np.isfinite(th)):
            conv.append(None)
            steady.append(None)
            failures.append(f'{name}: diverged')
            continue
        if op.db:
            value = peak - detect(scn.power, ideal_power(scn.power, th, op.direction))
            band = limits.band_db
        else:
            value = np.linalg.norm(th - op.theta_star, axis=1)
            band = limits.band_rad
        c = _settle(t, value <= band)
        conv.append(c)
        steady.append(float(np.sqrt(np.mean(value[late] ** 2))))
        if c is None:
            failures.append(f'{name}: not converged in {duration:g} s (band {band:g} {"dB" if op.db else "rad"})')
        elif c > limits.converge_s:
            failures.append(f'{name}: converged after {c:.1f} s > limit {limits.converge_s:g} s')
        limit = limits.loss_db if op.db else limits.error_rad
        if steady[-1] > limit:
            failures.append(f'{name}: steady {"loss" if op.db else "error"} {steady[-1]:.3g} '
                            f'{"dB" if op.db else "rad"} RMS > limit {limit:g}')
    tau = res.tau
    ok = np.all(np.isfinite(res.theta), axis=(0, 2))
    tau_ok = tau[:, ok] if ok.any() else np.zeros((len(t), 1, 2))
    torque_rms = np.sqrt((tau_ok[late] ** 2).mean(axis=0)).max(axis=0)
    torque_peak = np.abs(tau_ok).max(axis=(0, 1))
    dtau = np.abs(np.diff(tau_ok, axis=0)) * scn.rate_hz
    rate_peak = dtau.max(axis=(0, 1)) if len(dtau) else np.zeros(2)
    rate_lim = np.asarray(limits.max_torque_rate)
    shaped = float((dtau > rate_lim).any(axis=2).mean()) if len(dtau) else 0.0
    lim_t = np.minimum(np.asarray(limits.max_torque), np.asarray(es.max_torque))
    saturated = float((np.abs(tau_ok) >= lim_t * (1 - 1e-12)).any(axis=2).mean())
    if shaped > SHAPED:
        failures.append(f'max_torque_rate would shape {shaped * 100:.1f} % of the ticks (at most {SHAPED * 100:g} %)')
    if saturated > SHAPED:
        failures.append(f'the torque is at max_torque on {saturated * 100:.1f} % of the ticks '
                        f'(at most {SHAPED * 100:g} %)')
    return Check(names, duration, conv, steady, torque_rms, torque_peak, rate_peak, shaped, saturated, failures)


# --- the whole tuning --------------------------------------------------------------------------------
def tune(scn: Scenario, limits: Limits, check_duration: float | None = None,
         progress: Callable[[str], None] | None = None) -> TuneResult:
    """Choose the law for ``scn`` (module docstring) and check it in closed loop."""
    say = progress or (lambda _text: None)
    op = operating_point(scn)
    cost = cost_function(scn, op.direction, op.p0)
    postures = check_postures(scn, op, limits)
    stats = _dither_stats(scn.es.dither)
    sets: list[_GainSet] = []
    cheap: list[Candidate] = []
    for z1 in ZETA1:
        for ratio in ZETA2_RATIO:
            gains = _gains(scn, op, cost, (z1, z1 * ratio))
            if gains is not None:
                sets.append(_GainSet(scn, op, cost, postures, limits, (z1, z1 * ratio), gains, stats))
                cheap.append(_predict(sets[-1], sets[-1].epsilon(limits), limits))
    if not sets:
        raise NoTuning('no tuning: ' + ('the gimbal has no damping on a joint (plant.damping), and the averaged '
                                        'law adds stiffness only, so nothing would settle' if np.any(op.damping <= 0)
                                        else 'no gains give the averaged loop a positive stiffness at θ*'))
    say(f'{len(sets)} gain sets; {sum(not c.violations for c in cheap)} meet the limits before the latency model')
    order = sorted(range(len(sets)), key=lambda i: (cheap[i].excess, cheap[i].converge_max or math.inf,
                                                    cheap[i].loss_rms))
    judged: list[Candidate] = []
    tried: list[tuple[Candidate, Check]] = []
    for i in order[:LATENCY_EVALS]:
        gs = sets[i]
        say(f'latency model for ζ = {_pair(gs.zeta, ".2f")}, k = ({gs.es.k1:g}, {gs.es.k2:g})')
        cand = _with_latency(gs, cheap[i].es.epsilon, limits)
        judged.append(cand)
        if cand.violations:
            continue
        conv = cand.converge_max or 0.0
        duration = check_duration or math.ceil(max(limits.converge_s, 1.3 * conv) + SETTLE_S)
        say(f'closed-loop check of epsilon = {cand.es.epsilon:g}, k = ({cand.es.k1:g}, {cand.es.k2:g}): '
            f'{len(postures)} postures, {duration:g} s')
        chk = closed_loop_check(replace(scn, es=cand.es), op, postures, limits, duration)
        tried.append((cand, chk))
        if chk.ok:
            return TuneResult(replace(scn, es=cand.es), op, limits, postures, cand, chk, tried, judged, len(sets), [])
        if len(tried) >= CHECKS:
            break
    if tried:
        cand, chk = tried[0]
        reasons = [f'the closed-loop check of the {len(tried)} best predicted tuning(s) failed; the first: '
                   + '; '.join(chk.failures)]
        return TuneResult(replace(scn, es=cand.es), op, limits, postures, cand, chk, tried, judged, len(sets), reasons)
    best = min(judged, key=lambda c: c.excess)
    reasons = [f'the closest of {len(sets)} gain sets (damping ratios {_pair(best.zeta, ".2f")}, epsilon = '
               f'{best.es.epsilon:g} s) misses: ' + '; '.join(best.violations)]
    reasons += _bounds(op, scn, judged, limits)
    return TuneResult(replace(scn, es=best.es), op, limits, postures, best, None, [], judged, len(sets), reasons)


def _bounds(op: OperatingPoint, scn: Scenario, judged: list[Candidate], limits: Limits) -> list[str]:
    """What the gimbal and the receiver alone impose, in words."""
    rate = op.decay_limit
    out = [f'the gimbal\'s damping limits how fast any gains settle: the averaged loop decays at most at d/(2m) = '
           f'{rate[0]:.3g} 1/s on θ1 (time constant {1 / rate[0]:.3g} s) and {rate[1]:.3g} 1/s on θ2']
    met = [c.es.epsilon for c in judged if c.latency.stable and c.latency.margin >= limits.latency_margin]
    delay = latency.effective_delay(scn.receiver, scn.rate_hz)
    if met and delay > 1.5 / scn.rate_hz:
        out.append(f'the receiver\'s effective delay ({delay * 1e3:.0f} ms) took epsilon >= {min(met):.3g} s for '
                   f'latency margin {limits.latency_margin:g}: a dither that slow makes the loop slow '
                   f'(ε ω <= {AVERAGING:g}) or adds ripple')
    return out


# --- the report --------------------------------------------------------------------------------------
def _pair(v, fmt: str = '.3g') -> str:
    return f'({format(float(v[0]), fmt)}, {format(float(v[1]), fmt)})'


def report_lines(res: TuneResult) -> list[str]:
    op, c, lim, scn = res.op, res.chosen, res.limits, res.scenario
    unit = 'dB' if op.db else scn.power.unit
    rx = scn.receiver
    lines = [f'scenario {scn.name!r}: {scn.plant.model} plant, inertia {tuple(scn.plant.inertia)} kg·m², damping '
             f'{tuple(scn.plant.damping)} N·m·s/rad; {scn.power.model} pattern'
             + (f' θ3dB = {math.degrees(scn.power.beamwidth):.3f}°' if op.db else '')
             + ('; ideal receiver' if rx.ideal else
                f'; receiver {rx.report_rate(scn.rate_hz):g} Hz, latency {rx.latency_s * 1e3:g} ms, '
                f'filter {rx.time_constant_s * 1e3:g} ms') + f'; law at {scn.rate_hz:g} Hz',
             f'operating point: θ* = {_pair(op.theta_star, ".4f")} rad, h* = {op.h_star:.3g} {unit} '
             f'(p0 = {op.p0:g}{" chosen" if op.p0_chosen else ""}), curvature {_pair(np.diag(op.hessian))} '
             f'{unit}/rad², fastest averaged decay d/(2m) = {_pair(op.decay_limit)} 1/s']
    lines.append(f'{"tuning" if res.ok else "closest tuning"}: epsilon = {c.es.epsilon:g} s, k1 = {c.es.k1:g}, '
                 f'k2 = {c.es.k2:g} N·m/{unit}, p0 = {c.es.p0:g} (damping ratios {_pair(c.zeta, ".2f")}, natural '
                 f'frequencies {_pair(c.natural_frequency)} rad/s, stiffness {_pair(c.stiffness)} N·m/rad, '
                 f'slowest mode decays at {c.decay_rate:.3g} 1/s; {res.candidates} gain sets)')
    conv = c.converge_max
    lines.append('predicted (averaged system, latency model):')
    lines.append(f'  convergence: {"none within %g s" % lim.horizon_s if conv is None else f"{conv:.1f} s"} '
                 f'(worst of {len(res.postures)} postures; limit {lim.converge_s:g} s; band '
                 + (f'{lim.band_db:g} dB)' if op.db else f'{lim.band_rad:g} rad)'))
    err = f'{c.error_rms:.3g} rad RMS' + (f' ({c.error_rms / scn.power.beamwidth:.3f} θ3dB)' if op.db else '')
    lines.append(f'  steady pointing error: {err}, offset {_pair(c.steady_offset)} rad'
                 + (f'; loss {c.loss_rms:.3g} dB RMS (mean {c.loss_mean:.3g} dB; limit {lim.loss_db:g} dB)'
                    if op.db else f' (limit {lim.error_rad:g} rad)'))
    lines.append(f'  torque: RMS {_pair(c.torque_rms)} N·m, peak {_pair(c.torque_peak)} N·m; rate peak '
                 f'{_pair(c.torque_rate_peak)} N·m/s (limits {_pair(np.minimum(lim.max_torque, scn.es.max_torque))} '
                 f'N·m, {_pair(lim.max_torque_rate)} N·m/s)')
    lat = c.latency
    lines.append(f'  latency: effective delay {lat.delay_s * 1e3:.1f} ms = {lat.delay_over_epsilon:.3f} ε, limit '
                 f'{lat.delay_limit_s * 1e3:.1f} ms, margin {lat.margin:.2f} (required {lim.latency_margin:g}); '
                 f'{c.reports_per_period:.0f} reports per dither period; ε ω = {c.averaging:.3f}')
    for cand in res.judged:
        conv = cand.converge_max
        lines.append(f'considered: damping ratios {_pair(cand.zeta, ".2f")}, epsilon = {cand.es.epsilon:g} s, '
                     f'k = ({cand.es.k1:g}, {cand.es.k2:g}): convergence '
                     f'{"-" if conv is None else f"{conv:.1f} s"}, steady '
                     + (f'{cand.loss_rms:.3g} dB' if op.db else f'{cand.error_rms:.3g} rad')
                     + f', latency margin {cand.latency.margin:.2f}'
                     + (': ' + '; '.join(cand.violations) if cand.violations else ''))
    for cand, chk in res.tried:
        lines.append(f'closed-loop check of epsilon = {cand.es.epsilon:g}, k = ({cand.es.k1:g}, {cand.es.k2:g}): '
                     f'{len(chk.names)} postures, {chk.duration:g} s, source held at θ*'
                     + (': OK' if chk.ok else ': FAILED'))
        what = 'steady loss (dB RMS)' if op.db else 'steady error (rad RMS)'
        lines.append(f'  {"posture":16} {"converged":>10}  {"predicted":>10}  {what}')
        for name, got, pred, st in zip(chk.names, chk.converge_s, cand.converge_s, chk.steady):
            g = '-' if got is None else f'{got:.1f} s'
            p = '-' if pred is None else f'{pred:.1f} s'
            s = '-' if st is None else f'{st:.4f}'
            lines.append(f'  {name:16} {g:>10}  {p:>10}  {s}')
        lines.append(f'  torque: RMS {_pair(chk.torque_rms)} N·m, peak {_pair(chk.torque_peak)} N·m, rate peak '
                     f'{_pair(chk.torque_rate_peak)} N·m/s')
        for f in chk.failures:
            lines.append(f'  failed: {f}')
    return lines


def summary_lines(res: TuneResult) -> list[str]:
    """A few lines for the head of a written file: what was predicted and what the check measured."""
    c, op, lim = res.chosen, res.op, res.limits
    conv = c.converge_max
    steady = f'loss {c.loss_rms:.3g} dB RMS' if op.db else f'error {c.error_rms:.3g} rad RMS'
    lines = [f'predicted: convergence {"-" if conv is None else f"{conv:.1f} s"} (worst of {len(res.postures)} '
             f'check postures, band {lim.band_db:g} dB)' if op.db else
             f'predicted: convergence {"-" if conv is None else f"{conv:.1f} s"} (worst of {len(res.postures)} '
             f'check postures, band {lim.band_rad:g} rad)',
             f'  steady {steady}; torque RMS {_pair(c.torque_rms)} N·m, peak {_pair(c.torque_peak)} N·m, rate peak '
             f'{_pair(c.torque_rate_peak)} N·m/s',
             f'  latency: effective delay {c.latency.delay_s * 1e3:.1f} ms = {c.latency.delay_over_epsilon:.3f} ε, '
             f'margin {c.latency.margin:.2f}']
    chk = res.check
    if chk is not None:
        worst = max((v for v in chk.converge_s if v is not None), default=math.nan)
        st = max((v for v in chk.steady if v is not None), default=math.nan)
        lines.append(f'closed-loop check ({len(chk.names)} postures, {chk.duration:g} s, source held): convergence '
                     f'<= {worst:.1f} s, steady ' + (f'loss <= {st:.3g} dB RMS' if op.db else f'error <= {st:.3g} rad'))
        lines.append(f'  torque peak {_pair(chk.torque_peak)} N·m, rate peak {_pair(chk.torque_rate_peak)} N·m/s')
    return lines


def scenario_mapping(data: dict, res: TuneResult) -> dict:
    """The scenario mapping ``data`` (as read, overrides applied) with the tuned law in ``controller``."""
    out = dict(data)
    es = res.chosen.es
    out['controller'] = {**(data.get('controller') or {}), 'k1': float(es.k1), 'k2': float(es.k2),
                         'epsilon': float(es.epsilon), 'p0': float(es.p0)}
    return out


def controller_delay_limit(res: TuneResult) -> float:
    """es_controller's ``max_delay_over_epsilon`` for the chosen law: the predicted limit δc of the chain's
    delay, less the part the controller cannot measure (the receiver's filter and grid rounding: it sees
    the sample age and the report interval), in units of ε; inf when there is no prediction."""
    lat, scn = res.chosen.latency, res.scenario
    if lat is None or not math.isfinite(lat.delay_limit_s):
        return math.inf
    rx = scn.receiver
    seen = rx.latency_s + 0.5 * rx.jitter_s + 0.5 / rx.report_rate(scn.rate_hz)
    return float(round((lat.delay_limit_s - max(lat.delay_s - seen, 0.0)) / scn.es.epsilon, 3))
