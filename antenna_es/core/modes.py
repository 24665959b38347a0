"""Pointing modes around the ES law: search, peaking, hold, program track, and what a loss does.

Modes (:data:`MODES`):

``PEAKING``  the ES law on the measured power (plus the program track's feed-forward when an
             ephemeris is given: program track + ES peaking).
``SEARCH``   :class:`antenna_es.core.acquisition.Acquisition` around the angles where it began,
             followed on the encoders: search pattern, acquisition, cross scan to the best point;
             at rest there it hands over to PEAKING.
``HOLD``     commanded: the law runs on the cost held from the last present sample (the
             ``p_min`` gate's hold: the dither goes on, the averaged drive is ~0).
``PROGRAM``  the program track alone (the ephemeris, on the encoders).
``LOST``     the beacon was lost while peaking (power < floor + ``lost_margin`` for
             ``dwell_s``) and the policy is ``hold``: as HOLD until it returns.

Beacon-loss policy (``loss_policy``): ``hold`` → LOST; ``program`` → PROGRAM (HOLD's behaviour
without an ephemeris); ``search`` → LOST, then SEARCH after ``search_after_s``.  With ``hold``
or ``program``, ``search_after_s`` (inf: never) also starts a search.  A beacon present again
returns to PEAKING.  Every switch blends the torque linearly over ``blend_s`` from the old
mode's to the new one's, so no switch is a torque step; out of SEARCH or PROGRAM the old torque
is their servo's, still holding its last target (the search's end point, the ephemeris) as it fades.

Time is the controller's (s); angles rad; power in the law's unit (dBm for the dB patterns).
The search pattern, its tracking torque and the ephemeris come in as callables, so this module
holds only the logic (tested on its own in test/test_core_modes.py).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from antenna_es.errors import ConfigError

__all__ = ['LOSS_POLICIES', 'MODES', 'ModeManager', 'ModeParams']

MODES = ('SEARCH', 'PEAKING', 'HOLD', 'PROGRAM', 'LOST')
LOSS_POLICIES = ('hold', 'program', 'search')
#: a target: joint angles, rates and accelerations, each (2,)
Target = tuple[np.ndarray, np.ndarray, np.ndarray]


@dataclass(frozen=True)
class ModeParams:
    floor: float = -100.0            # receiver noise floor, power unit
    acquire_margin: float = 6.0      # beacon present at floor + this, dB
    lost_margin: float = 3.0         # beacon lost below floor + this, dB (< acquire_margin: hysteresis)
    dwell_s: float = 0.3             # present / lost this long to count, s
    blend_s: float = 0.5             # torque blend at a switch, s
    loss_policy: str = 'hold'
    search_after_s: float = math.inf  # lost this long → SEARCH, s (inf: never)
    start_mode: str = 'PEAKING'

    def __post_init__(self) -> None:
        for name in ('floor', 'acquire_margin', 'lost_margin', 'dwell_s', 'blend_s'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ConfigError(f'modes.{name} must be a finite number, got {value!r}')
        for name in ('dwell_s', 'blend_s'):
            if getattr(self, name) < 0:
                raise ConfigError(f'modes.{name} must be >= 0, got {getattr(self, name)!r}')
        if not 0 <= self.lost_margin < self.acquire_margin:
            raise ConfigError(f'modes.lost_margin ({self.lost_margin:g} dB) must be >= 0 and below acquire_margin '
                              f'({self.acquire_margin:g} dB): the hysteresis between lost and present')
        if self.loss_policy not in LOSS_POLICIES:
            raise ConfigError(f'modes.loss_policy {self.loss_policy!r} is unknown; allowed: {", ".join(LOSS_POLICIES)}')
        if not (self.search_after_s > 0 and not math.isnan(self.search_after_s)):
            raise ConfigError(f'modes.search_after_s must be > 0 (inf: never), got {self.search_after_s!r}')
        if self.loss_policy == 'search' and math.isinf(self.search_after_s):
            raise ConfigError('modes.loss_policy search needs a finite search_after_s (how long to wait for the '
                              'beacon before searching), s')
        if self.start_mode not in MODES or self.start_mode == 'LOST':
            raise ConfigError(f'modes.start_mode {self.start_mode!r} is not a mode to start in; allowed: SEARCH, '
                              f'PEAKING, HOLD, PROGRAM')


class ModeManager:
    """The mode logic for one dish (see the module text).

    ``law(t, p) -> (τ1, τ2)``: the ES law's step (with its own gates); ``law_advance(t)`` runs its
    phase on while another mode drives.  ``track(θ, θ̇, target) -> τ``: the encoder tracking torque.
    ``search(centre, t0)`` returns an :class:`~antenna_es.core.acquisition.Acquisition` (``update(t, p, θ)
    -> target``, ``phase``).  ``program(t) -> Target``:
    the ephemeris' joint target (None: no program track); ``feed_forward(θ, θ̇, target) -> τ`` its
    torque under ES peaking (default: none).
    """

    def __init__(self, params: ModeParams, law: Callable, law_advance: Callable, track: Callable | None = None,
                 search: Callable | None = None, program: Callable | None = None,
                 feed_forward: Callable | None = None) -> None:
        self.params = params
        self._law, self._advance = law, law_advance
        self._track, self._search, self._program, self._ff = track, search, program, feed_forward
        self.mode = ''
        self.events: list[tuple[float, str, str]] = []      # (t, mode, why), for logs and the mode timeline
        self.present: bool | None = None        # beacon present (None: no sample yet)
        self._since: float | None = None         # time the presence test began to disagree with `present`
        self._lost_at: float | None = None
        self._hold_p: float | None = None        # the last present sample (the held cost's power)
        self._blend_from: tuple[float, float] | None = None
        self._blend_t = -math.inf
        self._blend_target = None                # leaving an encoder mode: the target its servo holds
        self._last_tau = (0.0, 0.0)
        self._pattern = None                     # the running search (core.acquisition.Acquisition)
        self._exhausted = False
        self.target = None                       # the last target the tracking torque followed
        self._start_mode = params.start_mode

    # -- requests ---------------------------------------------------------------
    def request(self, mode: str, t: float, theta=None) -> str | None:
        """Switch to ``mode`` now (a service call); the reason when it cannot be, else None."""
        if mode not in MODES or mode == 'LOST':
            return f'mode {mode!r} cannot be commanded; allowed: SEARCH, PEAKING, HOLD, PROGRAM'
        if mode == 'SEARCH' and (self._search is None or self._track is None):
            return 'SEARCH needs a search pattern and joint states (encoders) for its tracking torque'
        if mode == 'PROGRAM' and (self._program is None or self._track is None):
            return 'PROGRAM needs an ephemeris (TLE and site) and joint states (encoders)'
        if mode == 'SEARCH' and theta is None:
            return 'SEARCH needs the current joint angles (no joint state yet)'
        try:
            self._enter(mode, t, 'commanded', theta)
        except ConfigError as exc:
            return f'SEARCH refused here: {exc}'
        return None

    def _enter(self, mode: str, t: float, why: str, theta=None) -> None:
        if mode == self.mode:
            return
        pattern = None
        if mode == 'SEARCH':           # built first: a search the limits refuse changes no mode
            try:
                pattern = self._search(np.asarray(theta, dtype=float), t)
            except ConfigError as exc:
                if why == 'commanded':
                    raise
                self.events.append((t, self.mode or 'PEAKING', f'search refused: {exc}'))
                if not self.mode:
                    self._enter('PEAKING', t, 'start (search refused)')
                elif self._lost_at is not None:
                    self._lost_at = t              # try again after another search_after_s
                return
        if self.mode:
            self._blend_from, self._blend_t = self._last_tau, t
            self._blend_target = None
            if self.mode in ('SEARCH', 'PROGRAM') and self.target is not None and self._track is not None:
                # the servo's torque is feedback: frozen, it would push the dish off for blend_s; it keeps
                # holding the last target (the search's end, at rest; the ephemeris) and fades out instead
                self._blend_target = self.target if self.mode == 'SEARCH' else self._program
        self.mode = mode
        self.events.append((t, mode, why))
        if mode == 'SEARCH':
            self._pattern = pattern
            self._exhausted = False
        if mode in ('LOST', 'PROGRAM') and self._lost_at is None:
            self._lost_at = t

    # -- per control period -------------------------------------------------------
    def step(self, t: float, p: float | None, theta=None, theta_dot=None) -> tuple[float, float]:
        """The torque of the period at ``t`` for the latest valid power ``p`` (None: none yet) and the
        encoder angles and rates (None: none)."""
        prm = self.params
        if not self.mode:
            start = self._start_mode
            if start == 'SEARCH' and theta is None:
                start = 'PEAKING'
            self._enter(start, t, 'start', theta)
        self._presence(t, p)
        mode = self.mode
        if mode == 'PEAKING' and self.present is False:
            self._on_loss(t)
        elif mode in ('LOST', 'PROGRAM') and self.present and self._lost_at is not None:
            self._lost_at = None
            self._enter('PEAKING', t, 'beacon back')
        elif mode in ('LOST', 'PROGRAM') and self._lost_at is not None and t - self._lost_at >= prm.search_after_s \
                and self._search is not None and theta is not None:
            self._enter('SEARCH', t, f'beacon lost for {prm.search_after_s:g} s', theta)
        if self.mode == 'PEAKING' and p is not None and p >= prm.floor + prm.lost_margin:
            self._hold_p = p                     # (a sample near the floor is not one to hold)
        tau = self._drive(t, p, theta, theta_dot)
        if t - self._blend_t < prm.blend_s and self._blend_from is not None:
            w = (t - self._blend_t) / prm.blend_s
            held = self._blend_target
            if held is not None and theta is not None and self.mode not in ('SEARCH', 'PROGRAM'):
                self._blend_from = tuple(self._track(theta, theta_dot, held(t) if callable(held) else held))
            tau = ((1 - w) * self._blend_from[0] + w * tau[0], (1 - w) * self._blend_from[1] + w * tau[1])
        self._last_tau = tau
        return tau

    def _presence(self, t: float, p: float | None) -> None:
        """``present`` with hysteresis and dwell: flips once the other side held for ``dwell_s``."""
        prm = self.params
        if self.present is None:
            if p is not None:            # the first sample decides at once
                self.present = bool(p >= prm.floor + prm.lost_margin)
            return
        if p is None:
            other = False
        elif self.present:
            other = p < prm.floor + prm.lost_margin
        else:
            other = p >= prm.floor + prm.acquire_margin
        if not other:
            self._since = None
        elif self._since is None:
            self._since = t
        if other and t - self._since >= prm.dwell_s:
            self.present = not self.present
            self._since = None

    def _on_loss(self, t: float) -> None:
        policy = self.params.loss_policy
        if policy == 'program' and self._program is not None and self._track is not None:
            self._enter('PROGRAM', t, 'beacon lost (loss_policy program)')
        else:
            self._enter('LOST', t, f'beacon lost (loss_policy {policy})')
        self._lost_at = t

    def _drive(self, t: float, p: float | None, theta, theta_dot) -> tuple[float, float]:
        mode = self.mode
        if mode == 'SEARCH' and theta is not None:
            return self._search_step(t, p, np.asarray(theta, float), np.asarray(theta_dot, float))
        if mode == 'PROGRAM' and theta is not None:
            self._advance(t)
            self.target = self._program(t)
            return tuple(self._track(theta, theta_dot, self.target))
        if mode in ('HOLD', 'LOST', 'PROGRAM') or (mode == 'SEARCH' and theta is None):
            if self._hold_p is None:
                self._advance(t)
                return (0.0, 0.0)
            return self._law(t, self._hold_p)
        if p is None:
            self._advance(t)
            return (0.0, 0.0)
        tau = self._law(t, p)
        if self._program is not None and self._ff is not None and theta is not None:
            ff = self._ff(theta, theta_dot, self._program(t))
            tau = (tau[0] + ff[0], tau[1] + ff[1])
        return tau

    def _search_step(self, t: float, p: float | None, theta: np.ndarray, theta_dot: np.ndarray):
        self._advance(t)
        acq = self._pattern
        target = self.target = acq.update(t, p, theta)
        if acq.phase == 'done':
            best = acq.best_angles
            self._enter('PEAKING', t, f'acquired: best {acq.best_power:.2f} at ({best[0]:.4f}, {best[1]:.4f}) rad')
            self._lost_at = None
            self.present = True
        elif acq.phase == 'exhausted' and not self._exhausted:
            self._exhausted = True
            self.events.append((t, 'SEARCH', 'search pattern covered without acquisition; holding its end'))
        return tuple(self._track(theta, theta_dot, target))
