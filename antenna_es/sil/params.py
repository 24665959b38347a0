"""Node parameters of a SIL run: from the scenario, ``-p node.param:=value`` overrides, params files."""
from __future__ import annotations

import json
import math
import re
from dataclasses import fields
from pathlib import Path
from typing import Any

import yaml

from antenna_es.errors import ConfigError

NODES = ('signal_source', 'es_controller', 'plant_simulator')
RECORDER = 'bag_recorder'
#: with the recorder: the 3D scene as a MarkerArray topic, so a bag opens in Foxglove's 3D panel
SCENE_MARKERS = 'scene_markers'
MARKERS_TOPIC = '/antenna_es/markers'
ERROR_TOPIC = '/antenna_es/pointing_error'          # (scene_markers' too)
#: the live Foxglove WebSocket server of ``antenna-es run --foxglove``
FOXGLOVE = 'foxglove_server'
#: Recorded topics (/clock is left out: the joint-state stamps carry the sim time).
RECORD_TOPICS = ('/joint_states', '/received_power', '/effort_controller/commands', '/signal_source/direction',
                 '/signal_source/level', '/signal_source/angles', '/es_controller/state', '/es_controller/mode',
                 '/diagnostics', MARKERS_TOPIC, ERROR_TOPIC)
LOCKSTEP_CLOCK_EVERY = 1000  # lockstep, no source_sync: /clock on every 1000th sample (0.5 Hz of sim time)


def lockstep_readers(record: bool, publish_state: bool, encoders: bool = False) -> dict[str, list[int]]:
    """``wait_subscribers`` of the lockstep pair: the readers a run starts, matched before the first
    volatile sample (docs/nodes.md, "Lockstep protocol").  The plant's power goes to the controller and the
    recorder, its joint states to the recorder, scene_markers (with the recorder) and, ``encoders``, the
    controller (a baseline, or es_controller with the pointing modes); the controller's commands to the
    plant and the recorder, its ~/state to the recorder."""
    rec = int(record)
    return {'plant_simulator': [1 + rec, 2 * rec + int(encoders)],
            'es_controller': [1 + rec, rec if publish_state else 0]}


def scene_parameters(beamwidth: float, plant: dict[str, Any]) -> dict[str, Any]:
    """scene_markers' (and foxglove_server's) parameters: the beam cone and the plant's joint names."""
    out: dict[str, Any] = {'beamwidth': float(beamwidth)}
    if 'joints' in plant:
        out['joints'] = plant['joints']
    return out
#: lockstep: plant_simulator and es_controller poll (yielding) this long for the peer's message before
#: they sleep (their ``busy_wait``; see cpu_layout and docs/nodes.md).  Far longer than a step's wait,
#: so a poll ends in a message unless the peer stalled.
LOCKSTEP_BUSY_WAIT = 0.002
#: realtime: how long es_controller (on a CPU of its own) polls for power samples between its ticks
#: before it sleeps.  0: it sleeps; polling won on an idle host but lost under host steal (docs/gimbal.md).
#: A gimbal computer with a core to spare may set es_controller's busy_wait itself.
REALTIME_BUSY_WAIT = 0.0
#: realtime: the SCHED_FIFO priority of plant_simulator's and es_controller's loops (every thread of
#: each), so that busy processes cannot starve either; a node that is refused it (no CAP_SYS_NICE, no
#: rtprio limit) runs on with normal scheduling and says so (docs/gimbal.md).  ``-p NODE.rt_priority:=0``
#: turns it off.
REALTIME_RT_PRIORITY = 50
#: realtime: the SCHED_FIFO priority ``antenna-es run`` gives signal_source and bag_recorder from
#: outside (they have no rt_priority of their own): above every normal process, below the loops
REALTIME_HELPER_PRIORITY = 20


def node_param_names(node: str) -> set[str]:
    """Parameter names a node declares (its module's PARAMS), plus use_sim_time."""
    import importlib
    module = importlib.import_module(f'antenna_es.nodes.{node}')
    return {p.name for p in module.PARAMS} | {'use_sim_time'}


def parse_override(text: str) -> tuple[str, str, Any]:
    """``node.param:=value`` → (node, param, value parsed as YAML, as ``ros2 param`` does)."""
    m = re.fullmatch(r'([A-Za-z_][A-Za-z0-9_]*)\.([A-Za-z_][A-Za-z0-9_.]*):=(.*)', text, flags=re.S)
    if not m:
        raise ConfigError(f'-p {text!r}: expected NODE.PARAM:=VALUE, e.g. es_controller.k1:=0.4')
    node, name, raw = m.groups()
    if node not in NODES:
        raise ConfigError(f'-p {text!r}: unknown node {node!r}; allowed: {", ".join(NODES)}')
    if name in ('mode', 'duration', 'trigger', 'paused', 'publish_clock'):
        raise ConfigError(f'-p {text!r}: {node}.{name} is set by run itself (use --mode / --duration)')
    known = node_param_names(node)
    if name not in known:
        raise ConfigError(f'-p {text!r}: {node} has no parameter {name!r}; it has: {", ".join(sorted(known))}')
    try:
        value = yaml.safe_load(raw) if raw.strip() else ''
    except yaml.YAMLError:
        value = raw
    return node, name, value


def _nested(flat: dict[str, Any]) -> dict[str, Any]:
    """``{'power.model': x}`` → ``{'power': {'model': x}}`` (the params-file layout)."""
    out: dict[str, Any] = {}
    for key, value in flat.items():
        parts = key.split('.')
        d = out
        for part in parts[:-1]:
            d = d.setdefault(part, {})
        d[parts[-1]] = value
    return out


def _float_list(values: Any) -> list[float]:
    return [float(v) for v in values]


def law_parameters(scn: Any) -> dict[str, Any]:
    """es_controller's law parameters for scenario ``scn`` (its controller section and rate)."""
    es = scn.es
    out = {'k1': float(es.k1), 'k2': float(es.k2), 'epsilon': float(es.epsilon), 'p0': float(es.p0),
           'dither': es.dither, 'max_torque': _float_list(es.max_torque), 'rate_hz': float(scn.rate_hz)}
    if math.isfinite(es.p_min):
        out['p_min'] = float(es.p_min)
    if es.fade_time > 0.0:
        out['fade_time'] = float(es.fade_time)
    return out


def modes_parameters(scn: Any) -> dict[str, Any]:
    """es_controller's ``modes.*`` parameters for scenario ``scn`` (its modes: section, plant and beam);
    {} when the modes are off."""
    m = scn.modes
    if not m.enabled:
        return {}
    from antenna_es.core.pointing import scenario_floor
    out: dict[str, Any] = {'modes.enabled': True, 'modes.beamwidth': float(scn.power.beamwidth),
                           'modes.floor': scenario_floor(scn), 'modes.plant_model': scn.plant.model,
                           'modes.inertia': _float_list(scn.plant.inertia),
                           'modes.damping': _float_list(scn.plant.damping)}
    for f in fields(m):
        if f.name not in ('enabled', 'floor', 'search'):
            value = getattr(m, f.name)
            out[f'modes.{f.name}'] = value if isinstance(value, str) else float(value)
    for f in fields(m.search):
        value = getattr(m.search, f.name)
        out[f'modes.search.{f.name}'] = value if isinstance(value, (str, int)) else float(value)
    return out


def node_parameters(scn: Any, theta0: Any, mode: str, duration: float, poll: bool = True) -> dict[str, dict[str, Any]]:
    """Each node's parameters for scenario ``scn`` (flat names, plain YAML values).

    ``poll``: whether the waiting nodes may poll (``busy_wait``): lockstep's pair, the realtime
    controller; :func:`run_sil` says no where they would have no CPU to poll on.
    """
    src, beacon = scn.source, scn.beacon
    # A moving source or an active beacon is published on every /clock tick at its time, and in
    # lockstep the plant waits for it (source_sync): sample k sees the source of t_k, as in core.loop.
    per_tick = not src.is_static or beacon.active
    plant: dict[str, Any] = {
        'model': scn.plant.model, 'inertia': _float_list(scn.plant.inertia),
        'damping': _float_list(scn.plant.damping), 'physics_rate_hz': float(scn.physics_rate_hz),
        'sample_rate_hz': float(scn.rate_hz), 'initial_position': _float_list(theta0),
        'initial_velocity': _float_list(scn.initial_velocity), 'seed': int(scn.seed), 'mode': mode,
        'duration': float(duration), 'publish_clock': True, 'paused': True,
        'source_sync': per_tick and mode == 'lockstep',
        # lockstep: nothing recorded reads /clock, but each tick wakes every use_sim_time node and stalls
        # the step, so it goes out rarely (docs/nodes.md, "Lockstep speed"); source_sync and realtime need it.
        'clock_every': LOCKSTEP_CLOCK_EVERY if mode == 'lockstep' and not per_tick else 1,
        'busy_wait': LOCKSTEP_BUSY_WAIT if mode == 'lockstep' and poll else 0.0,
        'rt_priority': REALTIME_RT_PRIORITY if mode == 'realtime' else 0,
    }
    from antenna_es.nodes.plant_simulator import PARAMS as PLANT_PARAMS
    plant_names = {p.name for p in PLANT_PARAMS}
    plant['power.model'] = scn.power.model
    for f in fields(scn.power):
        value = getattr(scn.power, f.name)
        name = f'power.{f.name}'
        if name in plant_names and f.name != 'model' and isinstance(value, (int, float)) \
                and not isinstance(value, bool):
            plant[name] = float(value)
    rx = scn.receiver
    for f in fields(rx):
        plant[f'receiver.{f.name}'] = float(getattr(rx, f.name))
    controller = {
        **law_parameters(scn), **modes_parameters(scn),
        'trigger': 'sample' if mode == 'lockstep' else 'timer', 'use_sim_time': True,
        # lockstep: ~/state follows from the recorded power, commands and sample count, and its delivery
        # slows every step (docs/nodes.md); -p es_controller.publish_state:=true
        'publish_state': mode != 'lockstep',
        'busy_wait': (LOCKSTEP_BUSY_WAIT if mode == 'lockstep' else REALTIME_BUSY_WAIT) if poll else 0.0,
        'rt_priority': REALTIME_RT_PRIORITY if mode == 'realtime' else 0,
    }
    # realtime: reports come at the receiver's rate, late; the watchdog must not take that for a loss
    slowest = rx.latency_s + rx.jitter_s + 2.0 / rx.report_rate(scn.rate_hz)
    if slowest > 0.25:
        controller['power_timeout'] = 2.0 * slowest
    source: dict[str, Any] = {'use_sim_time': True, 'motion': src.motion, 'seed': int(scn.seed),
                              'publish_on_clock': per_tick}
    if src.motion == 'static' and src.direction is not None:
        source['direction'] = _float_list(src.direction)
    else:
        source['theta'] = _float_list(src.theta)
    if src.motion == 'drift':
        source['drift_rate'] = _float_list(src.drift_rate)
    if src.steps:
        source['steps'] = json.dumps([list(row) for row in src.steps])
    if src.motion == 'leo_pass':
        source.update(peak_elevation=float(src.peak_elevation), pass_azimuth=float(src.pass_azimuth),
                      pass_duration=float(src.pass_duration),
                      pass_peak_time=float(src.pass_duration / 2 if src.pass_peak_time is None
                                           else src.pass_peak_time))
    if src.motion == 'waypoints':
        if src.waypoints_file:
            source['waypoints_file'] = str(Path(src.waypoints_file).resolve())
        else:
            source['waypoints'] = json.dumps([list(row) for row in src.waypoints])
    if src.motion == 'tle':
        from antenna_es.core.ephemeris import resolve_path
        source.update(tle_file=str(resolve_path(src.tle_file).resolve()), satellite=src.satellite or '',
                      site=_float_list(src.site), start_utc=src.start_utc, i_azimuth_deg=float(src.i_azimuth_deg))
    if beacon.active:
        source.update(fading_depth_db=float(beacon.fading_depth_db), fading_corr_time=float(beacon.fading_corr_time),
                      dropouts=json.dumps([list(row) for row in beacon.dropouts]))
    return {'signal_source': source, 'es_controller': controller, 'plant_simulator': plant}


def write_params_file(path: Path, node: str, params: dict[str, Any]) -> Path:
    path.write_text(yaml.safe_dump({node: {'ros__parameters': _nested(params)}}, sort_keys=False,
                                   allow_unicode=True))
    return path
