"""Program track (pointing from the ephemeris) alone and with the ES law peaking on top.

Controllers for :func:`antenna_es.core.loop.simulate` (``needs_angles``: they get the
encoder angles and rates, like :mod:`antenna_es.core.baselines`):

``ProgramTrack`` (``program``)
    the joint servo of :mod:`antenna_es.core.joint_track` on the ephemeris target
    ``Ephemeris.track(t)``: feed-forward of the predicted motion plus PD.  Its pointing
    is as good as the ephemeris: an aged TLE leaves its along-track error.
``ProgramTrackES`` (``program_es``)
    the same servo, its target shifted by an offset δ that the ES law
    (:class:`antenna_es.core.es_law.ESController`, unchanged) drives:

        τ = servo(θ, θ̇; θeph + δ, θ̇eph, θ̈eph) + τES,   δ̇i = gi · lowpass(τES,i) / mi,

    with m = (1, max(sin θ1, 0.2)²).  Why this combination: the ES torque's average over a
    dither period is the law's averaged gradient force −(ki² h / 2 Mi) ∂h/∂θi (the
    symmetric-product term of the paper's averaged system), and it stays so under the
    servo as long as the servo's bandwidth is far below the dither frequency 1/ε (the
    dish still answers the dither as a free inertia).  Simply adding τES to a stiff
    servo would leave the dish where kp (θeph − θ) balances that force: with this
    repository's gains kp is ~80 times the ES force's stiffness and ES would remove about
    1 % of the error.  Integrating the averaged ES torque into the servo's target
    instead keeps the servo stiff for the fast predicted motion and lets ES move the
    pointing, at the slow rate gi Ki, to where its gradient vanishes: the peak.  The
    1/sin²θ1 on azimuth makes that rate the same for cross-elevation errors (∂h/∂θ2
    carries sin θ1 twice: in the error and in the force).
    ``lowpass``: first order, ``offset_time_constant`` s, so that the dither (amplitude
    ki h/ε) leaves a ripple of ~gi ki h ε / τ rad in δ.  τES is ramped in over
    ``es_ramp_s`` from the first step: a dither switched on at full amplitude gives the
    dish a kick (the sine's antiderivative has a mean, ki h / Mi in rate) that the servo
    would chase for a second.

``ProgramParams`` is the scenario's ``program:`` section: the controller's own view of
the ephemeris (by default the source's TLE, site and start, aged by ``along_track_s``)
and the gains above.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from antenna_es.core.ephemeris import Ephemeris, load_tle
from antenna_es.core.es_law import ESController, ESParams
from antenna_es.core.joint_track import JointTracker, JointTrackParams
from antenna_es.errors import ConfigError

PROGRAM_CONTROLLERS = ('program', 'program_es')
MIN_SIN_THETA1 = 0.2            # the azimuth offset's metric factor is held below this (zenith keyhole)


@dataclass(frozen=True)
class ProgramParams:
    """The ``program:`` scenario section (module docstring).

    ``along_track_s``: the controller's ephemeris runs this many seconds behind the true
    satellite (an aged TLE; :meth:`Ephemeris.aged`).  ``tle_file``/``satellite``: another
    TLE set for the controller (default: the source's).  ``bandwidth`` (rad/s) and
    ``damping_ratio``: the servo's PD.  ``offset_gain`` (rad/s per N·m, per joint) and
    ``offset_time_constant`` (s): how the ES torque moves the servo's target; ``es_ramp_s``:
    the ES torque's ramp-in from the first step.  ``max_torque``: per-joint limit of the summed command, N·m.
    """

    along_track_s: float = 0.0
    tle_file: str | None = None
    satellite: str | None = None
    bandwidth: float = 5.0
    damping_ratio: float = 1.0
    offset_gain: tuple[float, float] = (5.0, 0.65)
    offset_time_constant: float = 0.5
    es_ramp_s: float = 1.0
    max_torque: tuple[float, float] = (np.inf, np.inf)

    def __post_init__(self) -> None:
        if not math.isfinite(float(self.along_track_s)):
            raise ConfigError(f'program.along_track_s must be finite, got {self.along_track_s!r}')
        og = np.asarray(self.offset_gain, dtype=float)
        if og.shape != (2,) or not np.all(np.isfinite(og)) or np.any(og < 0):
            raise ConfigError(f'program.offset_gain must be two finite numbers >= 0, got {self.offset_gain!r}')
        object.__setattr__(self, 'offset_gain', tuple(og.tolist()))
        tc = self.offset_time_constant
        if not (isinstance(tc, (int, float)) and math.isfinite(tc) and tc > 0):
            raise ConfigError(f'program.offset_time_constant must be a finite number > 0, got {tc!r}')
        ramp = self.es_ramp_s
        if not (isinstance(ramp, (int, float)) and math.isfinite(ramp) and ramp >= 0):
            raise ConfigError(f'program.es_ramp_s must be a finite number >= 0, got {ramp!r}')
        track = JointTrackParams(self.bandwidth, self.damping_ratio, self.max_torque)   # validates
        object.__setattr__(self, 'max_torque', track.max_torque)

    @property
    def track(self) -> JointTrackParams:
        return JointTrackParams(self.bandwidth, self.damping_ratio, self.max_torque)


class ProgramTrack:
    """Program track: the joint servo on the ephemeris target (module docstring)."""

    needs_angles = True
    name = 'program'

    def __init__(self, ephemeris: Ephemeris, tracker: JointTracker) -> None:
        self.ephemeris = ephemeris
        self.tracker = tracker
        self._turns: np.ndarray | None = None     # per trajectory: 2π k putting θ2's target near the encoder

    def target(self, t: float, theta) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The ephemeris target (θd, θ̇d, θ̈d) at ``t`` on the encoders' azimuth turn."""
        theta = np.asarray(theta, dtype=float)
        first = self._turns is None
        th, rate, acc = self.ephemeris.track(t, near=float(np.mean(theta[..., 1])) if first else None)
        if first:
            self._turns = 2 * np.pi * np.round((theta[..., 1] - th[1]) / (2 * np.pi))
        th = np.stack(np.broadcast_arrays(th[0], th[1] + self._turns), axis=-1)
        return th, rate, acc

    def step(self, t: float, power, theta=None, theta_dot=None) -> np.ndarray:
        return self.tracker.torque(theta, theta_dot, *self.target(t, theta))


class ProgramTrackES(ProgramTrack):
    """Program track with the ES law shifting its target to the power peak (module docstring)."""

    name = 'program_es'

    def __init__(self, ephemeris: Ephemeris, tracker: JointTracker, es: ESParams,
                 offset_gain=(5.0, 0.65), offset_time_constant: float = 0.5, es_ramp_s: float = 1.0) -> None:
        super().__init__(ephemeris, tracker)
        self.es = ESController(es)
        self.offset_gain = np.asarray(offset_gain, dtype=float)
        self.offset_time_constant = float(offset_time_constant)
        self.es_ramp_s = float(es_ramp_s)
        self._t_first: float | None = None
        self.offset: np.ndarray | None = None        # δ, rad, (2,) or (B, 2)
        self._mean_torque: np.ndarray | None = None  # low-passed τES
        self._t_last: float | None = None
        self._limit = np.asarray(tracker.params.max_torque)

    def step(self, t: float, power, theta=None, theta_dot=None) -> np.ndarray:
        tau_es = self.es.step(t, np.asarray(power, dtype=float))
        if self._t_first is None:
            self._t_first = t
        if t - self._t_first < self.es_ramp_s:
            tau_es = tau_es * ((t - self._t_first) / self.es_ramp_s)
        th, rate, acc = self.target(t, theta)
        if self.offset is None:
            self.offset = np.zeros(np.shape(theta))
            self._mean_torque = np.zeros(np.shape(theta))
        else:
            dt = t - self._t_last
            s1 = np.maximum(np.abs(np.sin(th[..., 0])), MIN_SIN_THETA1)
            metric = np.stack(np.broadcast_arrays(np.ones_like(s1), s1 * s1), axis=-1)
            self.offset = self.offset + dt * self.offset_gain * self._mean_torque / metric
            self._mean_torque = self._mean_torque + (-math.expm1(-dt / self.offset_time_constant)) * (
                tau_es - self._mean_torque)
        self._t_last = t
        tau = self.tracker.torque(theta, theta_dot, th + self.offset, rate, acc) + tau_es
        return np.clip(tau, -self._limit, self._limit)


def controller_ephemeris(scn, program: ProgramParams | None = None) -> Ephemeris:
    """The controller's ephemeris for scenario ``scn``: the source's TLE (or ``program.tle_file``), site
    and start, aged by ``program.along_track_s``."""
    program = program or scn.program
    truth = scn.source.ephemeris
    if truth is None:
        raise ConfigError(f'program track needs the site and start of a tle source: scenario {scn.name!r} '
                          f'has source motion {scn.source.motion!r}')
    tle = truth.tle if program.tle_file is None else load_tle(program.tle_file, program.satellite)
    return Ephemeris(tle, truth.site, truth.start_utc, float(program.along_track_s))


def make_program_controller(name: str, scn):
    """``program`` or ``program_es`` for scenario ``scn`` (its plant model, ``program:`` and ES law)."""
    if name not in PROGRAM_CONTROLLERS:
        raise ConfigError(f'controller {name!r} is unknown; allowed: {", ".join(PROGRAM_CONTROLLERS)}')
    prm = scn.program
    tracker = JointTracker(scn.plant, prm.track)
    eph = controller_ephemeris(scn, prm)
    if name == 'program':
        return ProgramTrack(eph, tracker)
    return ProgramTrackES(eph, tracker, scn.es, prm.offset_gain, prm.offset_time_constant, prm.es_ramp_s)
