"""The parameter files of ``launch/sil.launch.py``: the graph ``antenna-es run`` starts, for ``ros2 launch``.

The values come from :func:`antenna_es.sil.params.node_parameters`, as ``antenna-es run``'s do.  What run
does from outside the nodes, a launch file cannot: unpause the plant once the graph is connected (here
the plant starts unpaused; in lockstep it waits for the controller, the source and ``wait_subscribers``
readers before sample 0 anyway), pin CPUs (so no ``busy_wait`` polling), print the summary.  No rclpy.
"""
from __future__ import annotations

import json
import math
import tempfile
from datetime import datetime
from pathlib import Path
from typing import Any

from antenna_es.errors import ConfigError
from antenna_es.sil.params import (
    NODES,
    RECORD_TOPICS,
    RECORDER,
    SCENE_MARKERS,
    lockstep_readers,
    node_parameters,
    scene_parameters,
    write_params_file,
)


def sil_parameters(scenario: str = 'paper', posture: str = '', duration: float | str = '', mode: str = '',
                   record: bool = True, out: str = '') -> dict[str, dict[str, Any]]:
    """Each node's parameters (flat names) of the SIL graph of ``scenario``; ``''`` means the scenario's
    own ``sil:`` value (posture, duration, mode) or ``bags/<scenario>_<posture>_<time>`` (out)."""
    from antenna_es.core.scenario import load_scenario
    scn = load_scenario(scenario)
    sil = dict(scn.sil or {})
    try:
        duration = float(duration if duration not in ('', None) else sil.get('duration', 60.0))
    except ValueError:
        raise ConfigError(f'duration {duration!r} is not a number; it must be > 0 s') from None
    if not (math.isfinite(duration) and duration > 0):
        raise ConfigError(f'duration must be > 0 s, got {duration!r}')
    mode = mode or sil.get('mode', 'lockstep')
    if mode not in ('lockstep', 'realtime'):
        raise ConfigError(f'mode {mode!r} is unknown; allowed: lockstep, realtime')
    posture = posture or sil.get('posture') or next(iter(scn.postures), '')
    theta0 = scn.posture(posture).tolist() if posture else list(scn.initial_position)
    params = node_parameters(scn, theta0, mode, duration, poll=False)
    params['plant_simulator']['paused'] = False
    if mode == 'lockstep':
        for node, counts in lockstep_readers(record, params['es_controller']['publish_state'],
                                                bool(params['es_controller'].get('modes.enabled', False))).items():
            params[node]['wait_subscribers'] = counts
    if record:
        bag = Path(out) if out else Path('bags') / f'{Path(scenario).stem}_{posture or "initial"}_' \
            f'{datetime.now().strftime("%Y%m%d-%H%M%S")}'
        if bag.exists():
            raise ConfigError(f'{bag} exists already; not overwriting (give another out:=DIR)')
        custom = {'scenario': scn.name, 'scenario_yaml': Path(scn.path).read_text() if scn.path else '',
                  'scenario_path': str(scn.path or ''), 'posture': posture or 'initial',
                  'theta0': json.dumps(theta0), 'mode': mode, 'duration': repr(duration),
                  'node_parameters': json.dumps(params), 'power_unit': scn.power.unit,
                  'power_model': scn.power.model, 'source_motion': scn.source.motion,
                  'created_by': 'sil.launch.py', 'controller': 'es'}
        if scn.power.model != 'paper':
            custom['beamwidth'] = repr(float(scn.power.beamwidth))
        params[SCENE_MARKERS] = scene_parameters(scn.power.beamwidth, params['plant_simulator'])
        params[RECORDER] = {'output': str(bag.resolve()), 'topics': list(RECORD_TOPICS),
                            'custom_data': json.dumps(custom)}
    return params


def sil_params_files(directory: Path | None = None, **kwargs: Any) -> dict[str, Path]:
    """Write :func:`sil_parameters` as one params file per node (in ``directory``, else a new temporary
    one); ``{executable: file}``, the recorder (if any) first, as run starts it."""
    params = sil_parameters(**kwargs)
    directory = Path(directory) if directory is not None else Path(tempfile.mkdtemp(prefix='antenna_es_launch_'))
    directory.mkdir(parents=True, exist_ok=True)
    order = ([RECORDER, SCENE_MARKERS] if RECORDER in params else []) + list(NODES)
    return {node: write_params_file(directory / f'{node}.yaml', node, params[node]) for node in order}
