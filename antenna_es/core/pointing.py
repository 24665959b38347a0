"""Pointing modes wired to the ES law: the one integration the headless loop and the controller node use.

The scenario section ``modes:`` (:class:`ModesConfig`, off by default) holds the
:class:`~antenna_es.core.modes.ModeParams` fields, the acquisition search's
(``search:``, :class:`~antenna_es.core.acquisition.SearchParams`) and the encoder
tracking servo's gains.  :func:`build_modes` turns it, an ES law, the plant model
and the beamwidth into a :class:`~antenna_es.core.modes.ModeManager` for one dish;
:class:`antenna_es.core.controller.Controller` (``es_controller``) drives one, and
:class:`ModeController` one per trajectory for :func:`antenna_es.core.loop.simulate`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np

from antenna_es.core.acquisition import Acquisition, SearchParams
from antenna_es.core.es_law import ESController
from antenna_es.core.joint_track import JointTracker, JointTrackParams
from antenna_es.core.modes import MODES, ModeManager, ModeParams
from antenna_es.core.plant import PlantParams
from antenna_es.errors import ConfigError

__all__ = ['ENCODER_MODES', 'ModeController', 'ModesConfig', 'build_modes', 'modes_from_dict']

#: the modes that follow a target on the encoders (/joint_states)
ENCODER_MODES = ('SEARCH', 'PROGRAM')
_MODE_FIELDS = tuple(f.name for f in fields(ModeParams))


@dataclass(frozen=True)
class ModesConfig:
    """The ``modes:`` scenario section (docs/acquisition.md, "Pointing modes").

    ``enabled`` false: the plain ES law (every scenario without the section).  ``floor``: the receiver's
    noise floor in the power unit (None: the power model's ``floor_dbm``).  The next fields are
    :class:`ModeParams`'; ``search`` the acquisition search's; ``track_bandwidth`` (rad/s) and
    ``track_damping`` the PD of the servo that follows the search (and program) target on the encoders.
    """

    enabled: bool = False
    floor: float | None = None
    acquire_margin: float = ModeParams.acquire_margin
    lost_margin: float = ModeParams.lost_margin
    dwell_s: float = ModeParams.dwell_s
    blend_s: float = ModeParams.blend_s
    loss_policy: str = ModeParams.loss_policy
    search_after_s: float = ModeParams.search_after_s
    start_mode: str = ModeParams.start_mode
    search: SearchParams = field(default_factory=SearchParams)
    track_bandwidth: float = 5.0
    track_damping: float = 1.0

    def __post_init__(self) -> None:
        if not isinstance(self.enabled, bool):
            raise ConfigError(f'modes.enabled must be true or false, got {self.enabled!r}')
        if not isinstance(self.search, SearchParams):
            raise ConfigError(f'modes.search must be a mapping of search parameters, got {self.search!r}')
        self.mode_params(-100.0 if self.floor is None else self.floor)        # validates
        try:
            self.track_params()
        except ConfigError as exc:
            raise ConfigError(f'modes.track_{exc}') from None

    def mode_params(self, floor: float) -> ModeParams:
        return ModeParams(**{name: (floor if name == 'floor' else getattr(self, name)) for name in _MODE_FIELDS})

    def track_params(self, max_torque=(math.inf, math.inf)) -> JointTrackParams:
        return JointTrackParams(self.track_bandwidth, self.track_damping, max_torque)


def _check_keys(data: dict, cls, section: str) -> None:
    """Refuse keys that are not fields of the dataclass ``cls``, naming the allowed ones."""
    allowed = {f.name for f in fields(cls)}
    unknown = set(data) - allowed
    if unknown:
        raise ConfigError(f'unknown key(s) {", ".join(sorted(unknown))} in {section!r}; allowed: '
                          f'{", ".join(sorted(allowed))}')


def modes_from_dict(data) -> ModesConfig:
    """The ``modes:`` section (a mapping; its ``search:`` a mapping of SearchParams fields)."""
    if data is None:
        return ModesConfig()
    if not isinstance(data, dict):
        raise ConfigError(f"scenario section 'modes' must be a mapping, got {type(data).__name__}")
    _check_keys(data, ModesConfig, 'modes')
    data = dict(data)
    search = data.pop('search', None) or {}
    if not isinstance(search, dict):
        raise ConfigError(f"modes.search must be a mapping of search parameters, got {search!r}")
    _check_keys(search, SearchParams, 'modes.search')
    try:
        sp = SearchParams(**search)
    except ConfigError as exc:
        raise ConfigError(f'modes.{exc}') from None
    for key in ('search_after_s',):          # YAML has .inf; the command line may say inf
        if isinstance(data.get(key), str) and data[key].strip().lower() in ('inf', '+inf'):
            data[key] = math.inf
    try:
        return ModesConfig(search=sp, **data)
    except TypeError as exc:
        raise ConfigError(f'modes: {exc}') from None


def build_modes(cfg: ModesConfig, law: ESController, plant: PlantParams, beamwidth: float, floor: float,
                soft_limits=None, max_torque=(math.inf, math.inf), program=None) -> ModeManager:
    """A :class:`ModeManager` for one dish: ``law`` (stepped one sample at a time), the encoder servo on
    ``plant``'s model within ``max_torque`` (N·m), the search of ``cfg.search`` around where it begins
    (``beamwidth`` θ3dB rad, the known ``floor``, within ``soft_limits`` ``(lower, upper)`` rad) and
    ``program(t) -> (θ, θ̇, θ̈)`` (None: no ephemeris)."""
    tracker = JointTracker(plant, cfg.track_params(max_torque))
    search_params = cfg.search
    search_params.check_torque(plant, max_torque)

    def track(theta, theta_dot, target):
        tau = tracker.torque(theta, theta_dot, target[0], target[1], target[2])
        return float(tau[0]), float(tau[1])

    def search(centre, t0):
        return Acquisition(search_params, beamwidth, centre, t0, floor_dbm=floor, soft_limits=soft_limits)

    return ModeManager(cfg.mode_params(floor), law.step_one, law.advance_to, track=track, search=search,
                       program=program)


def scenario_floor(scn) -> float:
    """The floor the modes test presence against: ``modes.floor`` or the power model's ``floor_dbm``."""
    return float(scn.power.floor_dbm if scn.modes.floor is None else scn.modes.floor)


class ModeController:
    """The modes of scenario ``scn`` for a batch of ``batch`` dishes (one law and manager each), as a
    controller for :func:`antenna_es.core.loop.simulate`: ``step(t, p, θ, θ̇) -> τ`` (B, 2).

    ``mode_index`` (B,) int8: each dish's mode as an index into :data:`MODES` after the last step;
    ``events``: each dish's ``(t, mode, why)`` list."""

    needs_angles = True

    def __init__(self, scn, batch: int) -> None:
        if scn.power.model == 'paper':
            raise ConfigError('modes need a dB power model (gaussian or airy) with a beamwidth, not paper')
        floor = scenario_floor(scn)
        self.laws = [ESController(scn.es) for _ in range(batch)]
        # a tle source: the controller's ephemeris (the program: section's view) for PROGRAM, per dish
        self.programs = [_Program(scn) if scn.source.motion == 'tle' else None for _ in range(batch)]
        self.managers = [build_modes(scn.modes, law, scn.plant, scn.power.beamwidth, floor,
                                     max_torque=scn.es.max_torque, program=prog)
                         for law, prog in zip(self.laws, self.programs)]
        self.mode_index = np.full(batch, -1, dtype=np.int8)
        self._tau = np.zeros((batch, 2))

    @property
    def events(self) -> list[list[tuple[float, str, str]]]:
        return [m.events for m in self.managers]

    def step(self, t: float, power, theta, theta_dot) -> np.ndarray:
        power = np.asarray(power, dtype=float)
        for b, m in enumerate(self.managers):
            p = float(power[b])
            if self.programs[b] is not None:
                self.programs[b].theta = theta[b]
            self._tau[b] = m.step(t, p if math.isfinite(p) else None, theta[b], theta_dot[b])
            self.mode_index[b] = MODES.index(m.mode)
        return self._tau


class _Program:
    """``program(t) -> (θ, θ̇, θ̈)`` from scenario ``scn``'s controller ephemeris (core.program_track), on
    the encoders' azimuth turn (``theta``: the dish's latest angles, set before each step)."""

    def __init__(self, scn) -> None:
        from antenna_es.core.program_track import ProgramTrack, controller_ephemeris
        self._track = ProgramTrack(controller_ephemeris(scn), None)
        self.theta = None

    def __call__(self, t: float):
        return self._track.target(t, self.theta)
