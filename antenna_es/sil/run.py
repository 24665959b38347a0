"""One SIL run: configuration, the graph's start, connect and unpause, progress, stop and result."""
from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any, Callable, TextIO

from antenna_es.errors import AntennaEsError, ConfigError
from antenna_es.launch import Graph, NodeFailed, NodeProcess
from antenna_es.sil.monitor import Monitor
from antenna_es.sil.params import (
    FOXGLOVE,
    NODES,
    RECORD_TOPICS,
    RECORDER,
    SCENE_MARKERS,
    lockstep_readers,
    node_parameters,
    parse_override,
    scene_parameters,
    write_params_file,
)
from antenna_es.sil.placement import cpu_layout, helper_priorities
from antenna_es.sil.summary import bag_summary, scheduling_refused

CONNECT_TIMEOUT = 30.0       # s for the graph to come up and connect
STALL_TIMEOUT = 30.0         # s without simulated progress → failure
STOP_TIMEOUT = 15.0          # s per node to exit after SIGINT


@dataclass
class RunConfig:
    scenario: str = 'paper'
    posture: str | None = None
    theta0: tuple[float, float] | None = None
    duration: float | None = None
    mode: str | None = None
    out: Path | None = None
    overrides: list[str] = field(default_factory=list)
    controller: str = 'es'          # es | classical_es | step_track | cernml_es (baseline_controller's law)
    connect_timeout: float = CONNECT_TIMEOUT
    pin: str = 'auto'               # auto | off: CPU affinity of the nodes (see cpu_layout)
    record: bool = True             # False: no bag_recorder, no bag (--no-record)
    foxglove: int | None = None     # port of a live Foxglove WebSocket server (foxglove_server; 0: any free one)
    foxglove_host: str = '127.0.0.1'
    fork: bool = True               # nodes forked from a fork server (antenna_es.forkserver); False: fresh processes


@dataclass
class RunResult:
    out: Path | None
    log_dir: Path
    sim_time: float
    wall_time: float
    real_time_factor: float | None
    exit_codes: dict[str, int]
    metrics: dict[str, Any] | None
    topic_counts: dict[str, int]
    plant_summary: str | None
    #: the plant's final /diagnostics values (sim_time, samples, real_time_factor, ...), as published
    plant_final: dict[str, str] = field(default_factory=dict)
    #: wall seconds of each phase (see :data:`PHASES`), plus ``stop <node>``: from the plant's end to
    #: that node's exit, and ``stepping``: the plant's first sample to its last
    phases: dict[str, float] = field(default_factory=dict)
    #: es_controller's last /diagnostics values (its 'stopped' status: the whole run's counts)
    controller_final: dict[str, str] = field(default_factory=dict)
    #: each node's scheduling in words (the loops' from their statuses, the helpers' as run_sil set it)
    scheduling: dict[str, str] = field(default_factory=dict)


#: The phases of a run, in order, each ending at: the node processes started; every node subscribed
#: where the run needs it; the plant unpaused; the plant reported its end; every node exited; the bag
#: analysed.
PHASES = ('start', 'connect', 'unpause', 'simulate', 'stop', 'summary')


def default_out(scenario: str, posture: str) -> Path:
    stamp = datetime.now().strftime('%Y%m%d-%H%M%S')
    return Path('bags') / f'{Path(scenario).stem}_{posture}_{stamp}'


def recorder_available() -> bool:
    return (Path(__file__).parents[1] / 'nodes' / 'bag_recorder.py').is_file()


def _error_reason(proc: NodeProcess) -> str:
    """The node's own error line(s) if it printed any, else the tail of its output."""
    text = proc.output()
    lines = [ln for ln in text.splitlines() if ln.startswith('error:') or '[ERROR]' in ln]
    if lines:
        return '\n'.join(lines[-3:])
    return text[-3000:].strip() or '(no output)'


def _fail(proc: NodeProcess, what: str) -> AntennaEsError:
    code = proc.returncode
    if code == 2:
        return ConfigError(f'{proc.name} rejected its parameters (exit 2) {what}:\n{_error_reason(proc)}')
    return NodeFailed(f'{proc.name} exited with code {code} {what}:\n{_error_reason(proc)}\n'
                      f'(full log: {proc.stderr_path})')


def _check_alive(graph: Graph, what: str, allow: tuple[str, ...] = ()) -> None:
    for proc in graph.nodes.values():
        if proc.name in allow:
            continue
        if proc.poll() is not None:
            raise _fail(proc, what)


def _progress_line(status: dict[str, str], duration: float) -> str:
    t = status.get('sim_time', '0')
    rtf = status.get('real_time_factor', 'n/a')
    try:
        t_text = f'{float(t):6.1f}'
    except ValueError:
        t_text = t
    return f'  t = {t_text} / {duration:g} s sim, real-time factor {rtf}  [{status.get("state", "?")}]'


def _plant_figures(status: dict[str, str]) -> tuple[float | None, float | None, str | None]:
    """(wall s from the first sample to the last, real-time factor, summary line) from the plant's final
    /diagnostics values; the real-time factor is the simulated time over that same wall time."""
    try:
        sim = float(status['sim_time'])
    except (KeyError, ValueError):
        return None, None, None
    wall = None
    try:
        wall = float(status['wall_time_s'])
    except (KeyError, ValueError):
        try:                                 # a plant without wall_time_s: its factor is sim / that wall
            wall = sim / float(status['real_time_factor'])
        except (KeyError, ValueError, ZeroDivisionError):
            pass
    rtf = sim / wall if wall else None
    line = (f'finished: {status.get("samples", "?")} samples, {sim:.3f} s simulated in '
            + (f'{wall:.3f} s wall (real-time factor {rtf:.2f})' if wall else 'n/a s wall')
            + f', {status.get("commands_received", "?")} commands, {status.get("lockstep_timeouts", "?")} timeouts')
    return wall, rtf, line


def _import_summary_modules() -> None:
    import antenna_es.analysis.bag_adapter  # noqa: F401
    import antenna_es.analysis.report  # noqa: F401


def run_sil(cfg: RunConfig, progress: TextIO | None = sys.stderr,
            on_graph: Callable[[Graph], None] | None = None) -> RunResult:
    """Run one SIL experiment; ``on_graph(graph)`` is called once the graph is connected and placed."""
    t0 = time.monotonic()
    # the graph first: its fork server imports the nodes while the run is set up
    log_dir = Path(tempfile.mkdtemp(prefix='antenna_es_run_'))
    domain = os.environ.get('ROS_DOMAIN_ID')
    try:
        controller = 'es_controller' if cfg.controller == 'es' else 'baseline_controller'
        preload = ((RECORDER, SCENE_MARKERS) if cfg.record else ()) + \
            tuple(controller if n == 'es_controller' else n for n in NODES) + \
            ((FOXGLOVE,) if cfg.foxglove is not None else ())
        graph = Graph(domain_id=int(domain) if domain not in (None, '') else None, log_dir=log_dir,
                      fast_dds=True, fork=cfg.fork, preload=preload)
    except BaseException:
        shutil.rmtree(log_dir, ignore_errors=True)
        raise
    try:
        return _run(cfg, graph, progress, on_graph, t0)
    except BaseException:
        if not any(node.proc is not None for node in graph.nodes.values()):
            graph.close()
            shutil.rmtree(log_dir, ignore_errors=True)      # refused before any node ran: no logs to keep
        raise
    finally:
        graph.close()


def _run(cfg: RunConfig, graph: Graph, progress: TextIO | None, on_graph: Callable[[Graph], None] | None,
         t0: float) -> RunResult:
    marks: dict[str, float] = {}

    def mark(phase: str) -> None:
        marks[phase] = time.monotonic()
    from antenna_es.core.scenario import load_scenario
    scn = load_scenario(cfg.scenario)
    sil = dict(scn.sil or {})
    duration = float(cfg.duration if cfg.duration is not None else sil.get('duration', 60.0))
    mode = cfg.mode or sil.get('mode', 'lockstep')
    if mode not in ('lockstep', 'realtime'):
        raise ConfigError(f'mode {mode!r} is unknown; allowed: lockstep, realtime')
    if not (math.isfinite(duration) and duration > 0):
        raise ConfigError(f'--duration must be > 0 s, got {duration!r}')
    if cfg.theta0 is not None:
        theta0 = [float(v) for v in cfg.theta0]
        posture = 'theta0'
    else:
        posture = cfg.posture or sil.get('posture') or next(iter(scn.postures), None)
        theta0 = scn.posture(posture).tolist() if posture else list(scn.initial_position)
        posture = posture or 'initial'
    layout = cpu_layout(mode, cfg.pin)
    # Polling needs CPUs to poll on: on one CPU a poller slows the peer it waits for (see cpu_layout),
    # and the realtime controller polls only on its own CPU.
    poll = len(os.sched_getaffinity(0)) >= 2 and (mode == 'lockstep' or 'es_controller' in layout)
    params = node_parameters(scn, theta0, mode, duration, poll)
    from antenna_es.core.baselines import BASELINES
    if cfg.controller not in ('es',) + BASELINES:
        raise ConfigError(f'controller {cfg.controller!r} is unknown; allowed: es, {", ".join(BASELINES)}')
    if cfg.controller != 'es':           # same slot, topics and safety; the law reads the encoders
        params['es_controller'].update({'controller': cfg.controller, 'power_model': scn.power.model,
                                        'beamwidth': float(scn.power.beamwidth) if scn.power.model != 'paper'
                                        else 0.0})
        if cfg.controller == 'cernml_es':    # the scenario's tuning (core.baselines.CERNML_TUNED)
            from antenna_es.core.baselines import cernml_for_scenario
            tuned = cernml_for_scenario(scn)
            params['es_controller'].update({f'cernml.{k}': float(tuned.get(k, 0.0))
                                            for k in ('gain', 'amplitude', 'cost_target')})
    overrides: dict[str, dict[str, Any]] = {}
    for text in cfg.overrides:
        node, name, value = parse_override(text)
        params[node][name] = value
        overrides.setdefault(node, {})[name] = value
    # the helpers' priority is below the plant's (a bad value: the plant refuses it, with its reason)
    helper_of = params['plant_simulator'].get('rt_priority', 0)
    helper_of = helper_of if isinstance(helper_of, int) and not isinstance(helper_of, bool) else 0
    if not cfg.record and cfg.out is not None:
        raise ConfigError(f'--out {cfg.out} names the bag to write and --no-record writes none; give one of them')
    out = cfg.out if cfg.out is not None else default_out(cfg.scenario, posture)
    record = cfg.record and recorder_available()
    if mode == 'lockstep':
        # an encoder reader in the controller's slot: a baseline, or es_controller with the pointing modes
        encoders = cfg.controller != 'es' or bool(params['es_controller'].get('modes.enabled', False))
        readers = lockstep_readers(record, params['es_controller']['publish_state'], encoders)
        for node, counts in readers.items():
            if 'wait_subscribers' not in overrides.get(node, {}):
                params[node]['wait_subscribers'] = counts
    if record:
        if out.exists():
            raise ConfigError(f'{out} exists already; not overwriting (choose another --out)')
        if not out.parent.exists():
            out.parent.mkdir(parents=True, exist_ok=True)
    log_dir = graph.log_dir
    monitor: Monitor | None = None
    helpers: dict[str, str] = {}            # the scheduling run_sil gave signal_source and the recorder
    say = (lambda text: print(text, file=progress, flush=True)) if progress is not None else (lambda text: None)
    try:
        custom = {
            'scenario': scn.name, 'scenario_yaml': Path(scn.path).read_text() if scn.path else '',
            'scenario_path': str(scn.path or ''), 'posture': posture, 'theta0': json.dumps(theta0),
            'mode': mode, 'duration': repr(duration), 'node_overrides': json.dumps(overrides),
            'node_parameters': json.dumps(params), 'power_unit': scn.power.unit,
            'power_model': scn.power.model, 'source_motion': scn.source.motion,
            'created_by': 'antenna-es run', 'controller': cfg.controller,
            'cpu_pinning': json.dumps({n: sorted(c) for n, c in layout.items()}),
            'helper_rt_priority': json.dumps(helper_priorities(mode, helper_of)),
        }
        if scn.power.model != 'paper':          # for analyze without the scenario: θ3dB, rad
            custom['beamwidth'] = repr(float(scn.power.beamwidth))
        if record:
            rfile = write_params_file(log_dir / f'{RECORDER}.yaml', RECORDER, {
                'output': str(out.resolve()), 'topics': list(RECORD_TOPICS), 'custom_data': json.dumps(custom)})
            # the recorder brings its own Fast DDS profile (reader history limits)
            graph.add(RECORDER, ['--params-file', str(rfile)], dds_profile=False)
        # started unpinned so that their start-up uses every CPU; placed once connected
        for node in NODES:
            pfile = write_params_file(log_dir / f'{node}.yaml', node, params[node])
            exe = 'baseline_controller' if node == 'es_controller' and cfg.controller != 'es' else node
            graph.add(exe, ['--params-file', str(pfile)], name=node)
        scene_params = scene_parameters(scn.power.beamwidth, params['plant_simulator'])
        if record:
            mfile = write_params_file(log_dir / f'{SCENE_MARKERS}.yaml', SCENE_MARKERS, scene_params)
            graph.add(SCENE_MARKERS, ['--params-file', str(mfile)])
        if cfg.foxglove is not None:
            ffile = write_params_file(log_dir / f'{FOXGLOVE}.yaml', FOXGLOVE,
                                      {**scene_params, 'host': cfg.foxglove_host, 'port': int(cfg.foxglove)})
            graph.add(FOXGLOVE, ['--params-file', str(ffile)])
        say(f'antenna-es run: scenario {scn.name}, posture {posture} θ0 = ({theta0[0]:.4f}, {theta0[1]:.4f}) rad, '
            f'{duration:g} s {mode}, ROS domain {graph.domain_id}; logs in {log_dir}')
        if layout:
            say('CPU pinning: ' + ', '.join(f'{n} on {",".join(map(str, sorted(c)))}' for n, c in layout.items()
                                            if n in graph.nodes) + ' (--pin off: none)')
        if not cfg.record:
            say('note: --no-record: this run records nothing (no bag, no metrics)')
        elif not record:
            say('note: antenna_es.nodes.bag_recorder is not installed: this run records nothing')
        # the monitor's rclpy import and participant come up while the fork server imports the nodes
        monitor = Monitor(graph.domain_id, graph.dds_profile)
        graph.start()
        mark('start')
        # -- connect --------------------------------------------------------
        deadline = time.monotonic() + cfg.connect_timeout
        needs = {'/received_power': {'es_controller'}, '/effort_controller/commands': {'plant_simulator'},
                 '/signal_source/direction': {'plant_simulator'}}
        if record:
            needs['/joint_states'] = {SCENE_MARKERS}
        if cfg.foxglove is not None:                    # the live view from the first sample on
            for topic in ('/joint_states', '/received_power', '/effort_controller/commands'):
                needs.setdefault(topic, set()).add(FOXGLOVE)
        if record:
            for topic in RECORD_TOPICS:
                if topic == '/es_controller/state' and not params['es_controller'].get('publish_state', True):
                    continue                            # nothing publishes it: nothing to subscribe to
                if topic == '/es_controller/mode' and not params['es_controller'].get('modes.enabled', False):
                    continue
                needs.setdefault(topic, set()).add(RECORDER)
        while True:
            _check_alive(graph, 'while the graph was starting')
            missing = [f'{topic} <- {", ".join(sorted(nodes - monitor.subscribers(topic)))}'
                       for topic, nodes in needs.items() if nodes - monitor.subscribers(topic)]
            if not missing:
                break
            if time.monotonic() > deadline:
                raise NodeFailed(f'the graph did not connect within {cfg.connect_timeout:g} s; still missing '
                                 f'subscriptions: {"; ".join(missing)}\n(logs: {log_dir})')
            monitor.spin(0.02)
        mark('connect')
        for name, cpus in layout.items():
            if name in graph.nodes:
                graph.nodes[name].pin(cpus)
        for name, priority in helper_priorities(mode, helper_of).items():
            if name in graph.nodes:
                helpers[name] = graph.nodes[name].set_rt_priority(priority)
                if 'refused' in helpers[name]:
                    say(f'warning: {name} runs with {helpers[name]}: busy processes can delay it and, '
                        f'through it, the plant (docs/gimbal.md)')
        if on_graph is not None:
            on_graph(graph)
        monitor.set_parameter('plant_simulator', 'paused', False, timeout=10.0)
        mark('unpause')
        say('connected; simulating')
        # -- run ------------------------------------------------------------
        plant = graph.nodes['plant_simulator']
        last_print, last_line = time.monotonic(), ''
        refusals: set[str] = set()
        last_t, last_progress = -1.0, time.monotonic()
        while plant.poll() is None and monitor.plant_status.get('state') != 'finished':
            _check_alive(graph, 'during the run', allow=('plant_simulator',))
            monitor.spin(0.1)
            now = time.monotonic()
            try:
                t = float(monitor.plant_status.get('sim_time', 'nan'))
            except ValueError:
                t = math.nan
            if t > last_t:
                last_t, last_progress = t, now
            elif now - last_progress > STALL_TIMEOUT:
                raise NodeFailed(f'no simulated progress for {STALL_TIMEOUT:g} s (stuck at t = {last_t:g} s):\n'
                                 f'{_error_reason(plant)}\n(logs: {log_dir})')
            for line in scheduling_refused({'plant_simulator': monitor.plant_status,
                                            'es_controller': monitor.controller_status}, refusals):
                say(line)
            if now - last_print >= 1.0 and monitor.plant_status:
                line = _progress_line(monitor.plant_status, duration)
                if line != last_line:           # the plant's status comes about once a second too
                    say(line)
                    last_line, last_print = line, now
        mark('simulate')
        if record:                              # the summary's modules load while the nodes stop
            threading.Thread(target=_import_summary_modules, daemon=True).start()
        # -- stop -----------------------------------------------------------
        # The plant ends by itself (after every reader acknowledged its last messages); the controller
        # (its zero command) and the source stop meanwhile; the recorder and foxglove_server last, once every
        # publisher is gone.
        exits: dict[str, float] = {}
        def exited(name: str) -> None:
            exits.setdefault(name, time.monotonic())
        codes = graph.stop_together(['es_controller', 'signal_source', SCENE_MARKERS], signal.SIGINT,
                                    STOP_TIMEOUT, on_exit=exited)
        try:
            plant.proc.wait(STOP_TIMEOUT)
        except subprocess.TimeoutExpired:
            raise NodeFailed(f'plant_simulator did not exit within {STOP_TIMEOUT:g} s of its end:\n'
                             f'{_error_reason(plant)}\n(logs: {log_dir})') from None
        exits.setdefault('plant_simulator', time.monotonic())
        if plant.poll() != 0:
            raise _fail(plant, 'during the run')
        codes['plant_simulator'] = plant.returncode
        deadline = time.monotonic() + 1.0
        while (monitor.plant_status.get('state') != 'finished'
               or not monitor.controller_status.get('_message', '').startswith('stopped')) \
                and time.monotonic() < deadline:
            monitor.spin(0.02)                  # their last statuses, acknowledged before they exited
        final, controller_final = dict(monitor.plant_status), dict(monitor.controller_status)
        monitor.close()
        monitor = None
        # the recorder and the live view last: they take the final statuses and the zero command too
        last = [n for n in (RECORDER, FOXGLOVE) if n in graph.nodes]
        if last:
            codes.update(graph.stop_together(last, signal.SIGINT, STOP_TIMEOUT, on_exit=exited))
        mark('stop')
        bad = {n: c for n, c in codes.items() if c != 0}
        if bad:
            details = '\n'.join(f'{n} (exit {c}):\n{_error_reason(graph.nodes[n])}' for n, c in bad.items())
            raise NodeFailed(f'node(s) did not stop cleanly: {details}\n(logs: {log_dir})')
        wall, rtf, plant_line = _plant_figures(final)
        metrics, counts = None, {}
        if record:
            metrics, counts = bag_summary(out)
        mark('summary')
        phases, before = {}, t0
        for phase in PHASES:
            phases[phase] = marks[phase] - before
            before = marks[phase]
        for name, at in exits.items():
            phases[f'stop {name}'] = at - marks['simulate']
        if wall is not None:
            phases['stepping'] = wall
        return RunResult(out if record else None, log_dir, duration, wall if wall is not None else math.nan, rtf,
                         codes, metrics, counts, plant_line, final, phases, controller_final,
                         {**{n: v['scheduling'] for n, v in (('plant_simulator', final),
                                                             ('es_controller', controller_final))
                             if 'scheduling' in v}, **helpers})
    finally:
        if monitor is not None:
            monitor.close()
        if any(n.alive for n in graph.nodes.values()):
            try:
                graph.stop(signal.SIGINT, timeout=5.0)
            except Exception:        # noqa: BLE001 - never mask the original error
                pass
        graph.close()
