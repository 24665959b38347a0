"""Scenarios: one YAML file holds a whole experiment (plant, power, receiver, source, law, program track).

``config/scenarios/<name>.yaml`` (installed to ``share/antenna_es/config``).
:func:`load_scenario` takes a name or a path and returns a validated
:class:`Scenario`; unknown keys and bad values raise :class:`ConfigError`
naming the key.
"""
from __future__ import annotations

import os
import sys
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from antenna_es.core.beacon import BeaconParams
from antenna_es.core.es_law import ESParams
from antenna_es.core.plant import PlantParams
from antenna_es.core.pointing import ModesConfig, modes_from_dict
from antenna_es.core.power import PowerParams
from antenna_es.core.program_track import ProgramParams
from antenna_es.core.receiver import ReceiverParams
from antenna_es.core.source import SourceParams
from antenna_es.errors import ConfigError


@dataclass(frozen=True)
class Scenario:
    name: str = 'paper'
    description: str = ''
    duration: float = 100.0               # s, headless reference / reproduce
    seed: int = 0
    plant: PlantParams = field(default_factory=PlantParams)
    power: PowerParams = field(default_factory=PowerParams)
    source: SourceParams = field(default_factory=SourceParams)
    es: ESParams = field(default_factory=ESParams)
    beacon: BeaconParams = field(default_factory=BeaconParams)
    receiver: ReceiverParams = field(default_factory=ReceiverParams)
    program: ProgramParams = field(default_factory=ProgramParams)   # program track (core.program_track)
    modes: ModesConfig = field(default_factory=ModesConfig)         # pointing modes (core.pointing), off
    rate_hz: float = 500.0                # controller / power-sample rate
    physics_rate_hz: float = 1000.0       # plant RK4 step rate
    initial_position: tuple[float, float] = (1.9775, 0.7854)
    initial_velocity: tuple[float, float] = (0.0, 0.0)
    postures: dict[str, tuple[float, float]] = field(default_factory=dict)
    sil: dict[str, Any] = field(default_factory=dict)   # defaults of `antenna-es run`
    path: str | None = None

    def __post_init__(self) -> None:
        if self.beacon.active and self.power.model == 'paper':
            raise ConfigError('beacon fading/dropouts need a dB power model (gaussian or airy), not paper')
        for name in ('duration', 'rate_hz', 'physics_rate_hz'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0):
                raise ConfigError(f'{name} must be a finite number > 0, got {value!r}')
        ratio = self.physics_rate_hz / self.rate_hz
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ConfigError(f'physics_rate_hz ({self.physics_rate_hz}) must be a whole multiple of '
                              f'rate_hz ({self.rate_hz})')
        self.receiver.check_rate(self.rate_hz)
        if self.modes.enabled and self.power.model == 'paper':
            raise ConfigError('modes.enabled needs a dB power model (gaussian or airy) with a beamwidth, not paper')

    @property
    def substeps(self) -> int:
        """Plant RK4 steps per control period."""
        return int(round(self.physics_rate_hz / self.rate_hz))

    def posture(self, name_or_angles) -> np.ndarray:
        """Initial angles by posture name (``postures`` table) or as two numbers."""
        if isinstance(name_or_angles, str):
            if name_or_angles not in self.postures:
                allowed = ', '.join(self.postures) or 'none defined'
                raise ConfigError(f'posture {name_or_angles!r} is unknown in scenario {self.name!r}; '
                                  f'allowed: {allowed}')
            return np.asarray(self.postures[name_or_angles], dtype=float)
        return np.asarray(name_or_angles, dtype=float)

    def with_overrides(self, **changes) -> 'Scenario':
        return replace(self, **changes)


def config_dir() -> Path:
    """Where ``config/`` lives: $ANTENNA_ES_CONFIG, the source tree, or share/antenna_es."""
    env = os.environ.get('ANTENNA_ES_CONFIG')
    if env:
        return Path(env)
    here = Path(__file__).resolve().parents[2] / 'config'
    if (here / 'scenarios').is_dir():
        return here
    for prefix in [*os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep), sys.prefix]:
        if prefix:
            cand = Path(prefix) / 'share' / 'antenna_es' / 'config'
            if (cand / 'scenarios').is_dir():
                return cand
    raise ConfigError('cannot find antenna_es config/ (set ANTENNA_ES_CONFIG)')


def scenario_names() -> list[str]:
    return sorted(p.stem for p in (config_dir() / 'scenarios').glob('*.yaml'))


def _build(cls, data: Any, section: str):
    if data is None:
        return cls()
    if not isinstance(data, dict):
        raise ConfigError(f'scenario section {section!r} must be a mapping, got {type(data).__name__}')
    allowed = {f.name for f in fields(cls) if f.name != 'extra'}
    unknown = set(data) - allowed
    if unknown:
        raise ConfigError(f'unknown key(s) {", ".join(sorted(unknown))} in {section!r}; '
                          f'allowed: {", ".join(sorted(allowed))}')
    kwargs = {k: tuple(v) if isinstance(v, list) else v for k, v in data.items()}
    try:
        return cls(**kwargs)
    except ConfigError as exc:        # (a message that names section.key already needs no prefix)
        raise ConfigError(str(exc) if str(exc).startswith(f'{section}.') else f'{section}: {exc}') from None
    except (TypeError, ValueError) as exc:
        raise ConfigError(f'{section}: {exc}') from None


def scenario_from_dict(data: dict, path: str | None = None) -> Scenario:
    """Validate a scenario mapping (as read from YAML)."""
    if not isinstance(data, dict):
        raise ConfigError(f'scenario {path or ""} must be a YAML mapping')
    data = dict(data)
    plant = dict(data.pop('plant', {}) or {})
    top: dict[str, Any] = {}
    for key in ('physics_rate_hz', 'initial_position', 'initial_velocity'):
        if key in plant:
            top[key] = plant.pop(key)
    controller = dict(data.pop('controller', {}) or {})
    if 'rate_hz' in controller:
        top['rate_hz'] = controller.pop('rate_hz')
    sections = {
        'plant': _build(PlantParams, plant, 'plant'),
        'power': _build(PowerParams, data.pop('power', None), 'power'),
        'source': _build(SourceParams, data.pop('source', None), 'source'),
        'es': _build(ESParams, controller, 'controller'),
        'beacon': _build(BeaconParams, data.pop('beacon', None), 'beacon'),
        'receiver': _build(ReceiverParams, data.pop('receiver', None), 'receiver'),
        'program': _build(ProgramParams, data.pop('program', None), 'program'),
        'modes': modes_from_dict(data.pop('modes', None)),
    }
    allowed = {f.name for f in fields(Scenario)} - set(sections) - {'path'}
    unknown = set(data) - allowed
    if unknown:
        raise ConfigError(f'unknown scenario key(s) {", ".join(sorted(unknown))}; '
                          f'allowed: plant, power, source, controller, beacon, receiver, program, modes, '
                          f'{", ".join(sorted(allowed))}')
    top.update(data)
    for key in ('initial_position', 'initial_velocity'):
        if key in top:
            top[key] = tuple(float(v) for v in top[key])
    if 'postures' in top:
        top['postures'] = {str(k): tuple(float(x) for x in v) for k, v in (top['postures'] or {}).items()}
    try:
        return Scenario(**sections, **top, path=path)
    except TypeError as exc:
        raise ConfigError(f'scenario {path}: {exc}') from None


def apply_overrides(data: dict, overrides: dict[str, Any] | None) -> dict:
    """Set ``section.key`` (or top-level ``key``) values in a raw scenario mapping.

    Values given as strings are parsed as YAML (``'0.005'`` → 0.005,
    ``'[0.1, 0.2]'`` → a list), so command-line text works as it is.
    """
    data = dict(data)
    for dotted, value in (overrides or {}).items():
        if isinstance(value, str):
            try:
                value = yaml.safe_load(value)
            except yaml.YAMLError:
                raise ConfigError(f'override {dotted}={value!r} is not a valid value') from None
            if isinstance(value, str) and value.strip().lower() in ('nan', 'inf', '+inf', '-inf'):
                value = float(value)         # (YAML spells them .nan, .inf): checked as numbers below
        parts = dotted.split('.')
        if len(parts) > 2 or not all(parts):
            raise ConfigError(f'override key {dotted!r} must be KEY or SECTION.KEY (e.g. controller.epsilon)')
        if len(parts) == 1:
            data[parts[0]] = value
        else:
            section = dict(data.get(parts[0]) or {})
            section[parts[1]] = value
            data[parts[0]] = section
    return data


def scenario_data(name_or_path: str, overrides: dict[str, Any] | None = None) -> tuple[dict, Path]:
    """The raw mapping of a scenario (by name or file path) with ``overrides`` applied, and its path."""
    path = Path(name_or_path)
    if not (path.suffix in ('.yaml', '.yml') or os.sep in str(name_or_path)):
        path = config_dir() / 'scenarios' / f'{name_or_path}.yaml'
        if not path.is_file():
            raise ConfigError(f'scenario {name_or_path!r} is unknown; allowed: {", ".join(scenario_names())} '
                              f'(or a path to a scenario YAML file)')
    if not path.is_file():
        raise ConfigError(f'scenario file {path} does not exist')
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ConfigError(f'scenario file {path} is not valid YAML: {exc}') from None
    if not isinstance(data, dict):
        raise ConfigError(f'scenario file {path} must hold a YAML mapping')
    return apply_overrides(data, overrides), path


def load_scenario(name_or_path: str, overrides: dict[str, Any] | None = None) -> Scenario:
    """Load a scenario by name (``config/scenarios/NAME.yaml``) or by file path.

    ``overrides``: ``{'controller.epsilon': 0.005, ...}`` applied before validation.
    """
    data, path = scenario_data(name_or_path, overrides)
    return scenario_from_dict(data, str(path))
