"""Measurement delay and hold in the averaged system: the steady offset and the stability limit.

The law multiplies the dither ui(t/ε) by the *measured* cost.  With the receiver of
:mod:`antenna_es.core.receiver` (latency, jitter, reporting rate with hold, low-pass) and the
controller's own torque hold, the part of the measurement that carries the gradient, the
response ∇h · θosc of the cost to the O(ε) dither motion θosc = ε Σj Wj(t/ε) kj h Mj⁻¹ ej
(Wj the zero-mean second antiderivative of uj), arrives with a complex gain G(Ω) at each
dither harmonic Ω.  Averaging ui against it gives the correlation matrix

    Γij = −2 avg[ui · (G ⋆ Wj)] = −4 Re Σn>0 conj(ĉi,n) ŵj,n G(Ωn),    Γ = I undelayed,

and the averaged gradient torques become −½ h ki Σj Γij kj ∂jh / Mjj
(:func:`antenna_es.core.averaged.averaged_force` with ``correlation``).  For the
(cos, sin) pair and a pure delay d (one harmonic, Ω = 1/ε, G = g e^(−iδ), δ = d/ε)

    Γ = g [[cos δ, −sin δ], [sin δ, cos δ]]:

the gradient force is scaled by g and rotated by the dither phase lag δ; the
cross terms ±sin δ are circulatory (non-conservative) forces.  The oscillating velocity
Σ Ui Yi is driven by the slowly varying part of the measurement, which passes the
chain with unit gain, so the C(ω)ω correction of docs/averaging.md is unchanged.
The slow part itself arrives ``effective_delay(receiver, rate_hz)`` late, a delay of
the averaged system (a delay-differential equation; it matters little while that
delay is short against the slow time constants).

G(Ω) is the product of
- the receiver's response at Ω, obtained by running :class:`Receiver` itself on e^(iΩt)
  (latency rounded up to the sample grid, jitter and drops averaged over a seeded run,
  hold ≈ e^(−iΩ(Tr−Ts)/2) sin(ΩTr/2)/(n sin(ΩTs/2)), low-pass ≈ 1/(1 + iΩτ));
- the controller's zero-order hold of the torque on the inertia-dominated joint:
  e^(−iΩTs/2) x² cos x / sin² x with x = ΩTs/2 (half a control sample of delay).
The damping's phase lead on the joints, atan(dj/(Mj Ω)), is an O(ε) term of the next
order of averaging like others left out; it would move the paper's limit by < 1 %.

From the delayed averaged system: the steady offset is its equilibrium (force balance
with the C(ω)ω term), the stability its linearisation there (the slowest characteristic
root of the delay-differential equation), and the delay limit the smallest added
latency at which that root crosses into the right half-plane.  Derivation and the
closed-loop comparison: docs/averaging.md, "Measurement delay and hold".
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
from scipy import optimize

from antenna_es.core import averaged as av
from antenna_es.core.es_law import DITHERS, ESParams
from antenna_es.core.geometry import boresight
from antenna_es.core.plant import PlantParams, derivative, gimbal_inertia, initial_state
from antenna_es.core.power import PowerParams, ideal_power
from antenna_es.core.receiver import Receiver, ReceiverParams
from antenna_es.core.timing import sample_time

__all__ = ['LatencyPrediction', 'chain_correlation', 'dither_correlation', 'effective_delay', 'plant_response',
           'predict', 'receiver_response', 'sample_hold_response', 'stability']

HARMONICS = 31          # dither harmonics kept in Γ (a square wave's terms fall as n⁻⁴)
_REPORTS = 200          # reports averaged for a receiver response (400 reports = every age pattern twice)
_RANDOM_REPORTS = 2000  # ... when jitter or drops make the ages random (seeded)


@dataclass(frozen=True)
class LatencyPrediction:
    """What the delayed averaged system predicts for one loop (see the module docstring).

    ``delay_s``: phase delay of the whole measurement chain (receiver + half a control sample)
    at the dither fundamental, s; ``delay_over_epsilon`` = delay_s / ε (the phase lag is
    2π/T · delay_s/ε rad, T the dither's period: δ = d/ε for the (cos, sin) pair);
    ``samples_per_period``: receiver reports per dither period; ``steady_offset``: θ̄ − θ* of
    the averaged equilibrium, rad, per joint (NaN if there is none); ``delay_limit_s``: the
    largest chain delay up to which the loop converges: for a stable loop the next loss of
    stability as latency is added, for an unstable one the first loss above zero receiver
    latency (0 if it does not converge even there; inf if never).  Stability comes back
    near every whole dither period of delay (the correlation is periodic in the phase
    lag), so a stable loop may sit in such a later band; ``stable``: the equilibrium
    exists and attracts; ``margin`` = delay_limit_s / delay_s (> 1 exactly when stable; inf
    at zero delay).  Also: ``gain`` |G| at the fundamental, ``latency_limit_s`` (the
    receiver.latency_s at the limit, continuous; the receiver rounds latency up to the
    sample grid), ``low_frequency_delay_s`` (the slow part's delay), ``decay_rate`` (1/s,
    −max Re of the characteristic roots; < 0: grows) and ``correlation`` Γ.
    """

    delay_s: float
    delay_over_epsilon: float
    samples_per_period: float
    steady_offset: np.ndarray
    delay_limit_s: float
    stable: bool
    margin: float
    gain: float = 1.0
    latency_limit_s: float = math.inf
    low_frequency_delay_s: float = 0.0
    decay_rate: float = math.nan
    correlation: np.ndarray = field(default_factory=lambda: np.eye(2))

    def as_dict(self) -> dict:
        """Plain floats and lists (JSON)."""
        out = {}
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            out[name] = value.tolist() if isinstance(value, np.ndarray) else \
                bool(value) if isinstance(value, (bool, np.bool_)) else float(value)
        return out


# --------------------------------------------------------------------------
# the measurement chain at the dither harmonics
# --------------------------------------------------------------------------
@functools.lru_cache(maxsize=None)
def _harmonics(dither: str, count: int = HARMONICS) -> tuple[np.ndarray, float]:
    """Fourier coefficients ĉi,n (n = 1..count) of the dither pair, (2, count), and ν0 = 2π/T."""
    d = DITHERS[dither]
    m = 2048
    phase = (np.arange(m) + 0.5) * d.period / m          # midpoints: clear of a square wave's jumps
    u = np.stack(d.u(phase))
    nu0 = 2 * np.pi / d.period
    n = np.arange(1, count + 1)
    basis = np.exp(-1j * nu0 * n[:, None] * phase[None, :])    # (count, m)
    return u @ basis.T / m, nu0


def dither_frequencies(es: ESParams, count: int = HARMONICS) -> np.ndarray:
    """Angular frequencies Ωn = n 2π/(T ε) of the dither harmonics, rad/s."""
    _, nu0 = _harmonics(es.dither, count)
    return np.arange(1, count + 1) * nu0 / es.epsilon


def receiver_response(receiver: ReceiverParams, rate_hz: float, omega) -> np.ndarray:
    """Complex response of :class:`Receiver` at ``rate_hz`` samples/s to e^(iΩt), per Ω (rad/s).

    The receiver is run on the complex exponentials (identity reading: no noise or
    quantisation) and its held output correlated with them over a few hundred reports
    after its start-up; this is exactly the average of e^(−iΩ·age) of the held report
    times the filter's response, with the latency rounded up to the sample grid as the
    receiver does.  1 for the ideal receiver.
    """
    omega = tuple(float(w) for w in np.atleast_1d(np.asarray(omega, dtype=float)))
    return np.array(_receiver_response(receiver, float(rate_hz), omega))


@functools.lru_cache(maxsize=256)
def _receiver_response(receiver: ReceiverParams, rate_hz: float, omega: tuple[float, ...]) -> tuple:
    w = np.array(omega)
    if receiver.ideal:
        return tuple(np.ones(w.size, complex))
    rx = Receiver(receiver, rate_hz, seed=0)
    report = receiver.report_rate(rate_hz)
    random = receiver.jitter_s > 0 or receiver.drop_probability > 0
    warm = receiver.latency_s + receiver.jitter_s + 12 * receiver.time_constant_s + 3 / report
    n_warm = int(math.ceil(warm * rate_hz)) + 1
    n_avg = int(math.ceil((_RANDOM_REPORTS if random else _REPORTS) / report * rate_hz))
    acc = np.zeros(w.size, complex)
    for k in range(n_warm + n_avg):
        phasor = np.exp(1j * w * sample_time(k, rate_hz))
        rx.sample(k, phasor, _identity)
        if k >= n_warm:
            acc += rx.value * np.conj(phasor)
    return tuple(acc / n_avg)


def _identity(y):
    return y


def sample_hold_response(rate_hz: float, omega) -> np.ndarray:
    """The controller's torque hold seen at the samples, relative to a continuous law, per Ω.

    A zero-order hold of the torque on a double integrator, sampled: its z-transform
    Ts²(z+1)/(2(z−1)²) at z = e^(iΩTs) over −1/Ω², i.e. e^(−ix) x² cos x / sin² x with
    x = ΩTs/2: half a control sample of delay and a gain ≈ 1 − x²/... .
    """
    x = 0.5 * np.asarray(omega, dtype=float) / rate_hz
    with np.errstate(invalid='ignore', divide='ignore'):
        gain = np.where(x == 0, 1.0, x * x * np.cos(x) / np.sin(x) ** 2)
    return gain * np.exp(-1j * x)


def _chain(es: ESParams, receiver: ReceiverParams, rate_hz: float) -> np.ndarray:
    """G(Ωn) of every dither harmonic: receiver times torque hold, (HARMONICS,)."""
    w = dither_frequencies(es)
    return receiver_response(receiver, rate_hz, w) * sample_hold_response(rate_hz, w)


def plant_response(plant: PlantParams, theta, omega) -> np.ndarray:
    """Fk(Ω) = Ik iΩ / (Ik iΩ + Dk): each velocity component's damped response to its torque over
    the inertia-only one (a phase lead atan(Dk/(Ik Ω)) = O(ε)), shape (components, len(Ω)).

    Components: the body rates (Ix, Iy, Iz with damping d2, d1, d2) of the paper model, the
    joint rates (Iy, m22(θ1) with d1, d2) of the rigid one.
    """
    s = 1j * np.atleast_1d(np.asarray(omega, dtype=float))
    ix, iy, iz = plant.inertia
    d1, d2 = plant.damping
    if plant.model == 'paper':
        inertia, damping = np.array([ix, iy, iz]), np.array([d2, d1, d2])
    else:
        inertia = np.array([iy, float(gimbal_inertia(plant, float(np.asarray(theta)[0])))])
        damping = np.array([d1, d2])
    return inertia[:, None] * s / (inertia[:, None] * s + damping[:, None])


def chain_correlation(es: ESParams, chain: np.ndarray, extra_delay: float = 0.0) -> np.ndarray:
    """The 2×2 Γ of a measurement chain with response ``chain`` at the dither harmonics (the plant
    taken undamped), ``extra_delay`` s of pure latency added: g R(δ) for (cos, sin)."""
    c, nu0 = _harmonics(es.dither)
    n = np.arange(1, c.shape[1] + 1)
    w = -c / (n * nu0) ** 2                                   # ŵj,n: Wj'' = uj
    g = chain * np.exp(-1j * n * nu0 / es.epsilon * extra_delay)
    return -4.0 * np.real(np.einsum('in,jn->ij', np.conj(c), w * g))


def _correlations(es: ESParams, rate_hz: float, chain: np.ndarray, plant_f: np.ndarray,
                  extra_delay: float = 0.0) -> av.DitherCorrelation:
    """:class:`DitherCorrelation` from the chain and the plant's per-component response."""
    c, nu0 = _harmonics(es.dither)
    n = np.arange(1, c.shape[1] + 1)
    omega = n * nu0 / es.epsilon
    w = -c / (n * nu0) ** 2                                   # ŵ: Wj'' = uj
    big_u = c / (1j * n * nu0)                                # Û: Uj' = uj
    g = chain * np.exp(-1j * omega * extra_delay)
    grad = -4.0 * np.real(np.einsum('in,mn,kn->kim', np.conj(c), w, g * plant_f))
    x = 0.5 * omega / rate_hz                                 # the torque hold on the velocity: sinc x e^(−ix)
    zv = np.sinc(x / np.pi) * np.exp(-1j * x)
    ut = big_u[:, None, :] * (plant_f * zv)[None, :, :]       # Ũik per harmonic, (2, comps, H)
    vel = 2.0 * np.real(np.einsum('ikn,jln->ijkl', np.conj(ut), ut))
    return av.DitherCorrelation(grad, vel)


def dither_correlation(plant: PlantParams, es: ESParams, receiver: ReceiverParams, rate_hz: float, theta,
                       extra_delay: float = 0.0) -> av.DitherCorrelation:
    """The dither as the loop sees it near ``theta``: through ``receiver``, the torque hold at
    ``rate_hz`` and the damped plant; pass it to
    :func:`antenna_es.core.averaged.averaged_force` as ``correlation``.
    ``extra_delay``: latency added to ``receiver``'s, s (continuous, not rounded to samples).
    """
    chain = _chain(es, receiver, rate_hz)
    return _correlations(es, rate_hz, chain, plant_response(plant, theta, dither_frequencies(es)), extra_delay)


def effective_delay(receiver: ReceiverParams, rate_hz: float, epsilon: float | None = None,
                    dither: str = 'sincos') -> float:
    """The delay the theory uses for the measurement chain at control rate ``rate_hz``, s.

    The chain is the receiver (latency, jitter, hold, filter) and the controller's torque
    hold (half a control sample).  Without ``epsilon``: the delay of the slowly varying
    part of the measurement (the phase delay at 1 rad/s), about ``receiver.mean_delay``:
    latency + jitter/2 + half a report period + the filter's time constant, plus the
    receiver's rounding up to the sample grid (≈ Ts/2 for a jittered delay).  With
    ``epsilon``: the phase delay at the dither fundamental 2π/(Tε), which is what rotates
    the gradient force; the filter enters as atan(Ωτ)/Ω instead of τ.
    """
    slow = 1.0                                                # rad/s: far below any dither
    g = receiver_response(receiver, rate_hz, [slow])[0] * sample_hold_response(rate_hz, [slow])[0]
    low = float(-np.angle(g) / slow)
    if epsilon is None:
        return low
    _, nu0 = _harmonics(dither)
    w = nu0 / epsilon
    g = receiver_response(receiver, rate_hz, [w])[0] * sample_hold_response(rate_hz, [w])[0]
    phase = -np.angle(g)
    turns = round((low * w - phase) / (2 * np.pi))          # unwrap next to the low-frequency delay
    return float((phase + 2 * np.pi * turns) / w)


# --------------------------------------------------------------------------
# equilibrium and stability of the delayed averaged system
# --------------------------------------------------------------------------
def _cost_for(power: PowerParams, es: ESParams, theta_star):
    theta_star = np.asarray(theta_star, dtype=float)
    direction = boresight(theta_star)

    def h(theta):
        return es.p0 - ideal_power(power, theta, direction, theta_star if power.model == 'paper' else None)
    return h


def _roots(plant: PlantParams, es: ESParams, h, theta_eq, corrected: bool, correlation: av.DitherCorrelation,
           slow_delay: float) -> np.ndarray:
    """Characteristic roots of the averaged system linearised at ``theta_eq``.

    The force part A1 (a function of θ̄) acts ``slow_delay`` late: det(λ − A0 − A1 e^(−λd)) = 0,
    each root followed from the undelayed one by fixed-point iteration (|λ d| ≪ 1 here).
    """
    x_eq = initial_state(plant, np.asarray(theta_eq, dtype=float))
    n = x_eq.size
    step = 1e-5

    xs = x_eq + step * np.concatenate([np.eye(n), -np.eye(n)])          # central differences, one batch
    unforced = derivative(plant, xs, np.zeros(2))
    forced = av.averaged_derivative(plant, es, h, xs, corrected, correlation) - unforced
    a0 = ((unforced[:n] - unforced[n:]) / (2 * step)).T
    a1 = ((forced[:n] - forced[n:]) / (2 * step)).T
    roots = np.linalg.eigvals(a0 + a1)
    if slow_delay <= 0:
        return roots
    out = []
    for lam in roots:
        for _ in range(100):
            cand = np.linalg.eigvals(a0 + a1 * np.exp(-lam * slow_delay))
            new = cand[np.argmin(np.abs(cand - lam))]
            if abs(new - lam) < 1e-12 * max(1.0, abs(lam)):
                lam = new
                break
            lam = new
        out.append(lam)
    return np.array(out)


def _state(plant, es, h, theta_star, corrected, correlation, slow_delay, guess=None):
    """(offset, decay rate) at one Γ; (NaN offset, −inf) without an equilibrium."""
    try:
        start = theta_star if guess is None else guess
        offset = av.steady_offset(plant, es, h, start, corrected, correlation) + (start - theta_star)
    except RuntimeError:
        return np.full(2, np.nan), -math.inf
    roots = _roots(plant, es, h, theta_star + offset, corrected, correlation, slow_delay)
    return offset, float(-np.max(roots.real))


def _limit_extra(plant, es, h, theta_star, corrected, rate_hz, chain, plant_f, slow, start,
                 w1) -> float | None:
    """The smallest latency (s) added to the chain at which the loop loses stability, from ``start``
    (``start`` itself if it is unstable there; None if none within 1.5 dither periods).

    Scanned in steps of 0.1 rad of dither phase, each step's equilibrium started from the last,
    then refined by Brent's method on the decay rate.
    """
    def decay(extra, guess):
        corr = _correlations(es, rate_hz, chain, plant_f, extra)
        return _state(plant, es, h, theta_star, corrected, corr, slow + extra, guess)

    offset, rate = decay(start, None)
    if not rate > 0:
        return start
    step = 0.1 / w1
    lo, extra = start, start
    while extra < start + 1.5 * 2 * np.pi / w1:
        extra += step
        guess = theta_star + offset if np.all(np.isfinite(offset)) else None
        new_offset, rate = decay(extra, guess)
        if not rate > 0:
            if not math.isfinite(rate):              # no equilibrium: take the last stable step
                return lo
            return optimize.brentq(lambda e, g=guess: decay(e, g)[1], lo, extra, xtol=1e-3 * step)
        lo, offset = extra, new_offset
    return None


def stability(plant: PlantParams, es: ESParams, power: PowerParams, receiver: ReceiverParams, rate_hz: float,
              theta_star, extra_delay: float = 0.0, corrected: bool = True) -> tuple[np.ndarray, float]:
    """(steady offset θ̄ − θ*, decay rate 1/s) of the delayed averaged system: the part of
    :func:`predict` without the delay-limit search (a map over many delays calls this).

    ``extra_delay``: continuous latency added to ``receiver``'s, s.  The decay rate is
    −max Re of the characteristic roots (< 0: small deviations grow; −inf: no equilibrium).
    """
    theta_star = np.asarray(theta_star, dtype=float)
    h = _cost_for(power, es, theta_star)
    corr = _correlations(es, rate_hz, _chain(es, receiver, rate_hz),
                         plant_response(plant, theta_star, dither_frequencies(es)), extra_delay)
    return _state(plant, es, h, theta_star, corrected, corr, effective_delay(receiver, rate_hz) + extra_delay)


def predict(plant: PlantParams, es: ESParams, power: PowerParams, receiver: ReceiverParams, rate_hz: float,
            theta_star, corrected: bool = True) -> LatencyPrediction:
    """Steady offset, stability and delay limit of the ES loop behind ``receiver``.

    ``rate_hz``: the control (sample) rate; ``theta_star``: the source's joint angles (the
    cost minimum), rad.  The cost is ``es.p0 − ideal_power(power, θ)`` (noise-free), so
    this works for the paper's quadratic and for the dB patterns alike; the stability
    comes from the cost's curvature at the equilibrium.  ``corrected``: include the C(ω)ω
    term of docs/averaging.md (the closed loop has it).
    """
    theta_star = np.asarray(theta_star, dtype=float)
    h = _cost_for(power, es, theta_star)
    chain = _chain(es, receiver, rate_hz)
    plant_f = plant_response(plant, theta_star, dither_frequencies(es))
    _, nu0 = _harmonics(es.dither)
    w1 = nu0 / es.epsilon
    delay = effective_delay(receiver, rate_hz, es.epsilon, es.dither)
    slow = effective_delay(receiver, rate_hz)
    gain = float(abs(receiver_response(receiver, rate_hz, [w1])[0] * sample_hold_response(rate_hz, [w1])[0]))
    offset, decay = _state(plant, es, h, theta_star, corrected, _correlations(es, rate_hz, chain, plant_f), slow)
    stable = bool(np.all(np.isfinite(offset)) and decay > 0)

    # stable: the next loss of stability above this delay; unstable: the first one above zero latency
    start = 0.0 if stable else -receiver.latency_s
    extra = _limit_extra(plant, es, h, theta_star, corrected, rate_hz, chain, plant_f, slow, start, w1)
    if extra is None:
        delay_limit, latency_limit = math.inf, math.inf
    elif not stable and extra == start:
        delay_limit, latency_limit = 0.0, 0.0
    else:
        delay_limit, latency_limit = delay + extra, receiver.latency_s + extra
    margin = math.inf if delay == 0 else delay_limit / delay
    report = receiver.report_rate(rate_hz)
    return LatencyPrediction(
        delay_s=float(delay), delay_over_epsilon=float(delay / es.epsilon),
        samples_per_period=float(report * DITHERS[es.dither].period * es.epsilon),
        steady_offset=offset, delay_limit_s=float(delay_limit), stable=stable, margin=float(margin),
        gain=gain, latency_limit_s=float(latency_limit), low_frequency_delay_s=float(slow),
        decay_rate=decay, correlation=chain_correlation(es, chain))
