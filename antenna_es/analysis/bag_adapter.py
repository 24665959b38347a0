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
power or source message are dropped.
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
from antenna_es.core.geometry import direction_to_angles

__all__ = ['Aligned', 'RunData', 'TOPICS', 'load_run', 'scenario_from_custom_data', 'topic_file_stem']

#: Default topic names (DESIGN.md interface table).
TOPICS = {
    'joint_states': '/joint_states',
    'power': '/received_power',
    'commands': '/effort_controller/commands',
    'source': '/signal_source/direction',
    'clock': '/clock',
}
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


@dataclass
class Aligned:
    """One run on the joint-state time base (see the module docstring).

    ``t`` (T,) s from the first sample; ``theta`` (T, 2) rad; ``tau`` (T, 2) N·m
    (zeros without a command topic, then ``has_tau`` is False); ``power`` (T,) or
    None; ``source_theta`` (T, 2) rad; ``source_moving``: the direction changes.
    """

    t: np.ndarray
    theta: np.ndarray
    tau: np.ndarray
    power: np.ndarray | None
    source_theta: np.ndarray
    source_dir: np.ndarray
    has_tau: bool
    source_moving: bool
    time_base: str          #: 'header stamp' or 'log time'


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

    @property
    def message_count(self) -> int:
        return sum(t.message_count for t in self.topics.values())

    @property
    def power_unit(self) -> str:
        if self.scenario is not None:
            return str(self.scenario.power.unit)
        return str(self.custom_data.get('power_unit', 'paper'))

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
            t_abs, time_base = stamp, 'header stamp'
        else:
            t_abs, time_base = js['t'], 'log time'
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
        pw = self._get('power')
        if pw is not None and len(pw['t']) > 0:
            power, ok = held(pw, pw['data'])
            keep &= ok & np.isfinite(power)
        src = self._get('source')
        if src is not None and len(src['t']) > 0:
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
                rel = t_abs - t_abs[0]
                src_dir = np.array([source.direction_at(float(t)) for t in rel], dtype=float)
        else:
            raise AnalysisError(f'{self.path} has neither {self.topic_names["source"]} messages nor a scenario '
                                f'in custom_data; the source direction is unknown')
        if not keep.any():
            raise AnalysisError(f'{self.path}: no {js_topic} sample has a finite position with power and '
                                f'source data received')
        t_abs, theta, tau, src_dir = t_abs[keep], theta[keep], tau[keep], src_dir[keep]
        power = power[keep] if power is not None else None
        src_theta = direction_to_angles(src_dir)
        moving = bool(np.ptp(src_dir, axis=0).max() > 1e-9) if len(src_dir) else False
        return Aligned(t_abs - t_abs[0], theta, tau, power, src_theta, src_dir, has_tau, moving, time_base)


def load_run(path: str | os.PathLike[str], name: str | None = None,
             topic_names: dict[str, str] | None = None) -> RunData:
    """Read bag ``path`` into a :class:`RunData` (raises :class:`BagError` naming the path).

    ``topic_names`` overrides entries of :data:`TOPICS` (remapped recordings).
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
        decode_s = time.perf_counter() - tic
        custom = bag.custom_data
    run = RunData(path, name or (path.stem if path.is_file() else path.name), topics, custom, series,
                  log_times, start_ns, scenario_from_custom_data(custom), decode_s, names)
    return run
