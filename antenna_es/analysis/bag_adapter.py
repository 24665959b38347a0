"""Bag → arrays for the metrics and figures (no rclpy; decoding is the bag package's vectorised path).

:func:`load_run` reads one rosbag2 bag recorded by ``antenna-es run`` (or any bag
with the default topics) into a :class:`RunData`: every decodable topic as
numpy arrays (:meth:`antenna_es.bag.reader.BagReader.read_many`: one pass over
the chunks for all topics, no Python loop over messages), the scenario stored in
``custom_data`` when present, and per-topic log times for the timing metrics.

Alignment onto one time base (:meth:`RunData.aligned`): the trajectory's samples
are the ``/joint_states`` messages, their time the header stamp (sim time in
lockstep, wall time in realtime; receive time if the stamps are unusable),
relative to the first sample.  For sample k the power, torque and source
direction are the last ones *received before sample k+1* (log time): what the
plant held over ``[t_k, t_k+1)``, i.e. the power measured at θ_k and the
controller's answer τ_k, as in ``core.loop.simulate``.  Samples before the
first command have τ = 0 (the plant holds zero torque); samples before the first
power message are dropped.

The source direction comes from what the bag holds: ``/signal_source/direction``,
else the scenario in ``custom_data``.  A bag with neither (a real gimbal and
receiver) takes what :class:`Given` states (``antenna-es analyze --source`` or
``--scenario``), and without that it is analysed without a source: every figure
that needs none, the pointing figures left out (:attr:`Aligned.source_dir` None).
"""
from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from antenna_es.analysis.metrics import AnalysisError
from antenna_es.bag.errors import BagError
from antenna_es.bag.reader import SERIES_TYPES, BagReader, TopicInfo
from antenna_es.core.geometry import angle_between, angles_to_direction, direction_to_angles

__all__ = ['Aligned', 'Given', 'MODE_TYPE', 'POWER_UNITS', 'RunData', 'TOPICS', 'load_run', 'scenario_from_custom_data',
           'topic_file_stem']

#: Default topic names (DESIGN.md interface table), plus a stamped receiver's power
#: (geometry_msgs/msg/PointStamped, point.x = power, header stamp = sample time).
TOPICS = {
    'joint_states': '/joint_states',
    'power': '/received_power',
    'commands': '/effort_controller/commands',
    'source': '/signal_source/direction',
    'clock': '/clock',
    'power_stamped': '/received_power_stamped',
    'mode': '/es_controller/mode',
}
#: The controller's pointing mode (std_msgs/msg/String, published on change, transient local).
MODE_TYPE = 'std_msgs/msg/String'
#: Units of the received power (DESIGN.md: paper units for the paper pattern, dBm otherwise).
POWER_UNITS = ('dBm', 'paper')
#: A --source farther than this from the --scenario's source conflicts with it, rad.
_SAME_SOURCE_RAD = 1e-9
#: Topics of other types whose log times are read message by message (small ones only).
_SLOW_TIMES_LIMIT = 200_000


def scenario_from_custom_data(custom: dict[str, str]) -> Any:
    """The :class:`~antenna_es.core.scenario.Scenario` a bag's ``custom_data`` describes, or None.

    Accepted keys (first found wins): ``scenario_yaml`` (the scenario mapping as
    YAML text), ``scenario`` (YAML text of a mapping, or a scenario name or
    file), plus ``overrides`` (YAML/JSON mapping ``section.key: value``).
    A scenario that cannot be rebuilt gives None (analysis then runs without it).
    """
    from antenna_es.core.scenario import apply_overrides, load_scenario, scenario_from_dict
    from antenna_es.errors import AntennaEsError
    text = custom.get('scenario_yaml') or custom.get('scenario')
    if not text:
        return None
    overrides: dict[str, Any] | None = None
    if custom.get('overrides'):
        try:
            loaded = yaml.safe_load(custom['overrides'])
            overrides = loaded if isinstance(loaded, dict) else None
        except yaml.YAMLError:
            overrides = None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError:
        return None
    try:
        if isinstance(data, dict):
            return scenario_from_dict(apply_overrides(data, overrides), 'custom_data')
        if isinstance(data, str):
            return load_scenario(data, overrides)
    except AntennaEsError:
        return None
    return None


def topic_file_stem(topic: str) -> str:
    """``/effort_controller/commands`` → ``effort_controller_commands`` (CSV file names)."""
    stem = topic.strip('/').replace('/', '_')
    return stem or 'root'


def _given_error(option: str, value: Any, allowed: str) -> AnalysisError:
    return AnalysisError(f'{option} {value} is not allowed; {allowed}')


@dataclass(frozen=True)
class Given:
    """What ``antenna-es analyze`` is told about bags that do not record it themselves.

    A bag's own data comes first (its direction topic, its scenario in custom_data);
    these fill in what it lacks.  ``source_theta``: a static source at (θ1, θ2), rad
    (``--source``); ``scenario``: a core Scenario (``--scenario``: pattern, beamwidth,
    rates and the source motion); ``power_unit``: the recorded power's unit
    (``--power-unit``); ``peak_dbm``: the beam peak's power, dBm (``--peak-dbm``; implies
    dBm).  Contradictions raise :class:`AnalysisError` naming both options.
    """

    source_theta: tuple[float, float] | None = None
    scenario: Any = None
    scenario_label: str | None = None
    power_unit: str | None = None
    peak_dbm: float | None = None

    def __post_init__(self) -> None:
        if self.source_theta is not None:
            try:
                theta = tuple(float(v) for v in self.source_theta)
            except (TypeError, ValueError):
                theta = ()
            if len(theta) != 2 or not all(np.isfinite(theta)):
                raise _given_error('--source', ' '.join(map(str, np.atleast_1d(self.source_theta))),
                                   'two finite angles TH1 TH2 in rad are needed (θ1 zenith, θ2 azimuth)')
            object.__setattr__(self, 'source_theta', theta)
        if self.power_unit is not None and self.power_unit not in POWER_UNITS:
            raise _given_error('--power-unit', self.power_unit, f'allowed: {", ".join(POWER_UNITS)}')
        if self.peak_dbm is not None:
            if not (isinstance(self.peak_dbm, (int, float)) and np.isfinite(self.peak_dbm)):
                raise _given_error('--peak-dbm', self.peak_dbm, 'a finite power in dBm is needed')
            if self.power_unit == 'paper':
                raise AnalysisError('--peak-dbm and --power-unit paper contradict each other: --peak-dbm is '
                                    'for power in dBm; give one of them')
        scn = self.scenario
        if scn is None:
            return
        label = self.scenario_label or scn.name
        unit = str(scn.power.unit)
        if self.power_unit is not None and self.power_unit != unit:
            raise AnalysisError(f'--power-unit {self.power_unit} contradicts --scenario {label}, whose power '
                                f'is in {unit}; give one of them')
        if self.peak_dbm is not None and unit != 'dBm':
            raise AnalysisError(f'--peak-dbm is for power in dBm, but --scenario {label} has the '
                                f'{scn.power.model} pattern ({unit}); give one of them')
        if self.source_theta is not None:
            source = scn.source
            given = angles_to_direction(np.asarray(self.source_theta))
            apart = float(angle_between(given, source.direction_at(0.0))) if source.is_static else np.inf
            if apart > _SAME_SOURCE_RAD:
                where = (f'static at θ = ({", ".join(f"{v:.6g}" for v in source.angles_at(0.0))}) rad'
                         if source.is_static else f'moving ({source.motion})')
                raise AnalysisError(f'--source {" ".join(f"{v:g}" for v in self.source_theta)} conflicts with '
                                    f'the source of --scenario {label} ({where}); give --source or '
                                    f'--scenario, or both for the same static source')

    @property
    def unit(self) -> str | None:
        """The power unit these options state, if any."""
        if self.power_unit is not None:
            return self.power_unit
        if self.peak_dbm is not None:
            return 'dBm'
        return str(self.scenario.power.unit) if self.scenario is not None else None


@dataclass
class Aligned:
    """One run on the joint-state time base (see the module docstring).

    ``t`` (T,) s from the first sample; ``theta`` (T, 2) rad; ``tau`` (T, 2) N·m
    (zeros without a command topic, then ``has_tau`` is False); ``power`` (T,) or
    None; ``source_theta`` (T, 2) rad and ``source_dir`` (T, 3), or both None when
    the source is unknown; ``source_moving``: the direction changes;
    ``source_from``: where the direction came from (see :meth:`RunData.source_from`).
    """

    t: np.ndarray
    theta: np.ndarray
    tau: np.ndarray
    power: np.ndarray | None
    source_theta: np.ndarray | None
    source_dir: np.ndarray | None
    has_tau: bool
    source_moving: bool
    time_base: str          #: 'header stamp' or 'log time'
    source_from: str | None = None
    modes: dict[str, Any] | None = None     #: analysis.metrics.mode_timeline on ``t``, + ``topic``; None: no topic


@dataclass
class RunData:
    """What one bag holds, as arrays."""

    path: Path
    name: str
    topics: dict[str, TopicInfo]
    custom_data: dict[str, str]
    series: dict[str, dict[str, np.ndarray]]          #: decodable topics → read_series-format dict
    log_times: dict[str, np.ndarray]                  #: topic → log times, s since start_ns
    start_ns: int
    scenario: Any = None
    decode_s: float = 0.0                             #: time spent decoding messages, s
    topic_names: dict[str, str] = field(default_factory=lambda: dict(TOPICS))
    given: Given = field(default_factory=Given)
    scenario_from: str | None = None                  #: 'custom_data' | '--scenario' | None
    mode_messages: list[tuple[int, str]] | None = None  #: (log time ns, mode) of the mode topic; None: not recorded
    mode_note: str | None = None                        #: why (some of) the mode topic was left out

    def __post_init__(self) -> None:
        self.topic_names = {**TOPICS, **self.topic_names}
        if self.scenario is not None and self.scenario_from is None:
            self.scenario_from = 'custom_data'
        elif self.scenario is None and self.given.scenario is not None:
            self.scenario, self.scenario_from = self.given.scenario, '--scenario'

    @property
    def message_count(self) -> int:
        return sum(t.message_count for t in self.topics.values())

    @property
    def _own_power_unit(self) -> str | None:
        if self.scenario is not None and self.scenario_from == 'custom_data':
            return str(self.scenario.power.unit)
        return self.custom_data.get('power_unit')

    @property
    def power_unit(self) -> str:
        """The bag's own (its scenario's, custom_data ``power_unit``), else the given one, else paper."""
        return str(self._own_power_unit or self.given.unit or 'paper')

    @property
    def power_unit_assumed(self) -> bool:
        """True when nothing states the power's unit (no scenario, no custom_data, no option)."""
        return self._own_power_unit is None and self.given.unit is None

    @property
    def power_peak(self) -> float | None:
        """The given beam peak (``--peak-dbm``) if the power is in dBm; None: the observed maximum."""
        return self.given.peak_dbm if self.power_unit == 'dBm' else None

    def source_from(self) -> str | None:
        """Where the source direction comes from: the direction topic, the scenario
        (``scenario NAME (custom_data)`` or ``--scenario NAME``), ``--source θ1 θ2``; None: unknown."""
        src = self._get('source')
        if src is not None and len(src['t']) > 0:
            return self.topic_names['source']
        if self.scenario is not None:
            label = self.given.scenario_label or self.scenario.name
            return f'--scenario {label}' if self.scenario_from == '--scenario' else \
                f'scenario {self.scenario.name} (custom_data)'
        if self.given.source_theta is not None:
            return '--source ' + ' '.join(f'{v:g}' for v in self.given.source_theta)
        return None

    def notes(self) -> list[str]:
        """The given options this bag did not use, and why (its own data came first); what of the mode
        topic was left out."""
        g, out = self.given, []
        origin = self.source_from() or ''
        if g.source_theta is not None and not origin.startswith('--'):
            out.append(f'--source not used: the source comes from {origin}')
        if g.scenario is not None and self.scenario_from == 'custom_data':
            out.append(f'--scenario {g.scenario_label or g.scenario.name} not used: the bag names scenario '
                       f'{self.scenario.name} in custom_data')
        if self.mode_note:
            out.append(self.mode_note)
        own = self._own_power_unit
        if g.power_unit is not None and own is not None and own != g.power_unit:
            out.append(f'--power-unit {g.power_unit} not used: the bag\'s power is in {own}')
        if g.peak_dbm is not None and self.power_peak is None:
            out.append(f'--peak-dbm not used: the bag\'s power is in {self.power_unit}, not dBm')
        return out

    def power_series(self) -> tuple[str, dict[str, np.ndarray], np.ndarray] | None:
        """(topic, series, power values) of the received power: ``/received_power``, else the stamped
        receiver's ``point.x``; None if the bag has neither."""
        for key, field_name in (('power', 'data'), ('power_stamped', 'point')):
            series = self._get(key)
            if series is not None and len(series['t']) > 0 and field_name in series:
                values = series[field_name] if field_name == 'data' else series['point'][:, 0]
                return self.topic_names[key], series, values
        return None

    @property
    def beamwidth(self) -> float | None:
        """θ3dB, rad, for dB patterns (gaussian, airy); None for the paper's quadratic cost."""
        if self.scenario is not None:
            return float(self.scenario.power.beamwidth) if self.scenario.power.model != 'paper' else None
        if 'beamwidth' in self.custom_data:
            try:
                value = float(self.custom_data['beamwidth'])
            except ValueError:
                return None
            return value if np.isfinite(value) and value > 0 else None
        return None

    @property
    def nominal_rate_hz(self) -> float | None:
        return float(self.scenario.rate_hz) if self.scenario is not None else None

    @property
    def mode(self) -> str | None:
        """``'lockstep'`` or ``'realtime'`` as ``antenna-es run`` stored it in custom_data; None if unknown."""
        mode = self.custom_data.get('mode')
        return mode if mode in ('lockstep', 'realtime') else None

    @property
    def node_parameters(self) -> dict[str, dict[str, Any]]:
        """custom_data ``node_parameters`` (JSON: node → its parameters); {} if absent or unreadable."""
        try:
            data = json.loads(self.custom_data.get('node_parameters') or '{}')
        except ValueError:
            return {}
        return {str(k): v for k, v in data.items() if isinstance(v, dict)} if isinstance(data, dict) else {}

    def node_rate_hz(self, node: str, key: str) -> float | None:
        """Positive finite rate parameter ``key`` of ``node`` from :attr:`node_parameters`, else the scenario's."""
        value = self.node_parameters.get(node, {}).get(key)
        try:
            rate = float(value) if value is not None and not isinstance(value, bool) else None
        except (TypeError, ValueError):
            rate = None
        if rate is not None and np.isfinite(rate) and rate > 0:
            return rate
        return self.nominal_rate_hz

    def _get(self, key: str) -> dict[str, np.ndarray] | None:
        return self.series.get(self.topic_names[key])

    def aligned(self) -> Aligned:
        """The run on one time base; raises :class:`AnalysisError` naming what is missing."""
        js_topic = self.topic_names['joint_states']
        js = self._get('joint_states')
        if js is None or len(js['t']) == 0:
            known = ', '.join(sorted(self.topics)) or 'none'
            raise AnalysisError(f'{self.path} has no {js_topic} messages (sensor_msgs/msg/JointState); '
                                f'analysis needs them (recorded topics: {known})')
        pos = js['position']
        if pos.ndim != 2 or pos.shape[1] < 2:
            raise AnalysisError(f'{self.path}: {js_topic} carries {pos.shape[1] if pos.ndim == 2 else 0} '
                                f'position(s) per message; two joints (θ1, θ2) are needed')
        names = [str(n) for n in js.get('name', [])]
        cols = [0, 1]
        if 'tilt' in names and 'azimuth' in names:
            cols = [names.index('tilt'), names.index('azimuth')]
        theta = pos[:, cols]
        log = js['log_time']
        stamp = js['stamp']
        if stamp.size and np.all(np.isfinite(stamp)) and np.all(np.diff(stamp) >= 0) and stamp[-1] > stamp[0]:
            t_ns, time_base = js['stamp_ns'], 'header stamp'
        else:
            t_ns, time_base = log, 'log time'
        # s from the first joint state, from int ns (float epoch seconds resolve only 0.24 µs)
        t_rel = (t_ns - t_ns[0]) * 1e-9
        next_log = np.append(log[1:], np.iinfo(np.int64).max)
        keep = np.all(np.isfinite(theta), axis=1)

        def held(series: dict[str, np.ndarray], values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            idx = np.searchsorted(series['log_time'], next_log, side='left') - 1
            ok = idx >= 0
            return values[np.maximum(idx, 0)], ok

        tau = np.zeros_like(theta)
        cmd = self._get('commands')
        has_tau = cmd is not None and len(cmd['t']) > 0
        if has_tau:
            data = cmd['data']
            if data.ndim != 2 or data.shape[1] < 2:
                raise AnalysisError(f'{self.path}: {self.topic_names["commands"]} carries fewer than two '
                                    f'torques per message; [τ1, τ2] is expected')
            tau, ok = held(cmd, data[:, :2])
            tau = np.where(ok[:, None], tau, 0.0)
        power = None
        pw = self.power_series()
        if pw is not None:
            power, ok = held(pw[1], pw[2])
            keep &= ok & np.isfinite(power)
        origin = self.source_from()
        src = self._get('source')
        src_dir: np.ndarray | None = None
        if origin == self.topic_names['source'] and src is not None:
            vec = src['vector']
            norm = np.linalg.norm(vec, axis=1, keepdims=True)
            good = np.isfinite(norm[:, 0]) & (norm[:, 0] > 0)
            if not good.any():
                raise AnalysisError(f'{self.path}: {self.topic_names["source"]} holds no usable direction')
            src_dir, ok = held(src, np.where(good[:, None], vec / np.where(norm > 0, norm, 1.0), np.nan))
            first_good = vec[np.argmax(good)] / norm[np.argmax(good)]
            src_dir = np.where(ok[:, None], src_dir, first_good)          # before the first: the first
            keep &= np.all(np.isfinite(src_dir), axis=1)
        elif self.scenario is not None:         # no source topic: the scenario's source motion
            source = self.scenario.source
            if getattr(source, 'is_static', True):
                d = np.asarray(source.direction_at(0.0), dtype=float)
                src_dir = np.broadcast_to(d, (theta.shape[0], 3)).copy()
            else:                                # fallback only: one call per sample
                src_dir = np.array([source.direction_at(float(t)) for t in t_rel], dtype=float)
        elif self.given.source_theta is not None:
            d = angles_to_direction(np.asarray(self.given.source_theta))
            src_dir = np.broadcast_to(d, (theta.shape[0], 3)).copy()
        if not keep.any():
            what = 'power and source data' if src_dir is not None else 'power data'
            raise AnalysisError(f'{self.path}: no {js_topic} sample has a finite position with {what} received')
        t_rel, theta, tau = t_rel[keep], theta[keep], tau[keep]
        power = power[keep] if power is not None else None
        src_theta = None
        moving = False
        if src_dir is not None:
            src_dir = src_dir[keep]
            src_theta = direction_to_angles(src_dir)
            moving = bool(np.ptp(src_dir, axis=0).max() > 1e-9) if len(src_dir) else False
        modes = None
        if self.mode_messages is not None:
            # each mode on the trajectory's time base: the time of the latest joint state received before it
            from antenna_es.analysis.metrics import mode_timeline
            m_log = np.array([ns for ns, _ in self.mode_messages], dtype=np.int64)
            idx = np.maximum(np.searchsorted(log, m_log, side='right') - 1, 0)
            t_mode = np.maximum((t_ns[idx] - t_ns[keep][0]) * 1e-9, 0.0)
            modes = {'topic': self.topic_names['mode'],
                     **mode_timeline(t_mode, [m for _, m in self.mode_messages], float(t_rel[-1] - t_rel[0]))}
        return Aligned(t_rel - t_rel[0], theta, tau, power, src_theta, src_dir, has_tau, moving, time_base,
                       origin if src_dir is not None else None, modes)


def load_run(path: str | os.PathLike[str], name: str | None = None,
             topic_names: dict[str, str] | None = None, given: Given | None = None) -> RunData:
    """Read bag ``path`` into a :class:`RunData` (raises :class:`BagError` naming the path).

    ``topic_names`` overrides entries of :data:`TOPICS` (remapped recordings); ``given``:
    what the bag lacks and the user states (:class:`Given`).
    """
    path = Path(path)
    names = dict(TOPICS, **(topic_names or {}))
    with BagReader(path) as bag:
        topics = bag.topics
        if not topics or bag.message_count == 0:
            raise BagError(f'{path} holds no messages (an empty recording); nothing to analyse')
        start_ns = bag.start_time
        tic = time.perf_counter()
        log_times: dict[str, np.ndarray] = {}
        series = bag.read_many([topic for topic, info in topics.items() if info.msgtype in SERIES_TYPES])
        for topic, info in topics.items():
            if topic in series:
                log_ns = series[topic]['log_time']
            elif info.message_count <= _SLOW_TIMES_LIMIT:      # e.g. /diagnostics: few messages
                log_ns = np.fromiter((m.log_time for m in bag.messages([topic])), dtype=np.int64, count=-1)
            else:
                continue
            log_times[topic] = (log_ns - start_ns) * 1e-9       # relative: keeps ns resolution
        modes, mode_note = _mode_messages(bag, names['mode'])
        decode_s = time.perf_counter() - tic
        custom = bag.custom_data
    run = RunData(path, name or (path.stem if path.is_file() else path.name), topics, custom, series,
                  log_times, start_ns, scenario_from_custom_data(custom), decode_s, names, given or Given(),
                  mode_messages=modes, mode_note=mode_note)
    return run


def _mode_messages(bag: BagReader, topic: str) -> tuple[list[tuple[int, str]] | None, str | None]:
    """(log time ns, mode name) of the mode topic in receive order (None if the bag does not record it
    usably), and a note on what was left out."""
    from antenna_es.bag.cdr import CdrFormatError, string_data
    info = bag.topics.get(topic)
    if info is None:
        return None, None
    if info.msgtype != MODE_TYPE:
        return None, (f'{topic} left out: it is {info.msgtype}, a mode topic is {MODE_TYPE} '
                      f'(data = SEARCH, PEAKING, HOLD, PROGRAM or LOST)')
    out, bad = [], []
    for msg in bag.messages([topic]):
        try:
            out.append((msg.log_time, string_data(msg.data).strip()))
        except CdrFormatError as exc:
            bad.append(str(exc))
    out.sort(key=lambda item: item[0])
    note = f'{len(bad)} {topic} message(s) left out: {bad[0]}' if bad else None
    return (out or None), note
