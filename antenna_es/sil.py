"""``antenna-es run``: one SIL experiment as a graph of node processes, recorded to a bag.

What a launch file plus ``ros2 bag record`` would do, with bounded waits:

1. the scenario (``config/scenarios/<name>.yaml``) gives every node's
   parameters; ``-p node.param:=value`` overrides them; one params file per
   node (``node: ros__parameters: ...``) is written to the log directory;
2. ``bag_recorder``, ``signal_source``, ``es_controller`` and ``plant_simulator``
   start as OS processes in an isolated ROS domain (:class:`antenna_es.launch.Graph`);
   the plant starts ``paused`` and publishes ``/clock``; the others use sim time;
3. once the graph is connected (the recorder subscribed to every recorded
   topic, the plant's peers there) the plant is unpaused through its parameter
   service; progress (sim time, real-time factor) from its ``/diagnostics``
   goes to stderr about once a second;
4. the plant stops by itself after ``duration`` s of sim time; every other node
   gets SIGINT (the recorder last) and every exit code is checked;
5. the summary comes from the bag (``antenna_es.analysis``).

A node that exits early or a graph that never connects fails the run at once
with that node's output; a bad parameter value is rejected by the node at
start and reported here (exit 2).
"""
from __future__ import annotations

import json
import math
import os
import re
import signal
import sys
import tempfile
import time
from dataclasses import dataclass, field, fields
from datetime import datetime
from pathlib import Path
from typing import Any, Callable, TextIO

import yaml

from antenna_es.errors import AntennaEsError, ConfigError
from antenna_es.launch import Graph, NodeFailed, NodeProcess

NODES = ('signal_source', 'es_controller', 'plant_simulator')
RECORDER = 'bag_recorder'
#: Recorded topics (/clock is left out: the joint-state stamps carry the sim time).
RECORD_TOPICS = ('/joint_states', '/received_power', '/effort_controller/commands', '/signal_source/direction',
                 '/signal_source/level', '/signal_source/angles', '/es_controller/state', '/diagnostics')
CONNECT_TIMEOUT = 30.0       # s for the graph to come up and connect
STALL_TIMEOUT = 30.0         # s without simulated progress → failure
STOP_TIMEOUT = 15.0          # s per node to exit after SIGINT
LOCKSTEP_CLOCK_EVERY = 1000  # lockstep, no source_sync: /clock on every 1000th sample (0.5 Hz of sim time)
#: lockstep: plant_simulator and es_controller poll (yielding) this long for the peer's message before
#: they sleep (their ``busy_wait``; see cpu_layout and docs/nodes.md).  A period: a step waits about
#: 0.1 ms, so a poll ends in a message unless the peer stalled.
LOCKSTEP_BUSY_WAIT = 0.002
#: realtime: how long es_controller (on a CPU of its own) polls for power samples between its ticks
#: before it sleeps.  0: it sleeps.  Polling won interleaved 15 s runs on one evening (p99 period error
#: 0.15-0.99 against 1.1-1.6 ms) but lost all four interleaved 30 s pairs on a host with 5-18 % steal
#: (p99 1.8-4.7 against 0.8-1.8 ms; 487-499 against 499.1-499.9 Hz): a vCPU that never halts was
#: preempted by the host for longer (docs/gimbal.md).  A gimbal computer with a core to spare may
#: set es_controller's busy_wait itself.
REALTIME_BUSY_WAIT = 0.0


@dataclass
class RunConfig:
    scenario: str = 'paper'
    posture: str | None = None
    theta0: tuple[float, float] | None = None
    duration: float | None = None
    mode: str | None = None
    out: Path | None = None
    overrides: list[str] = field(default_factory=list)
    controller: str = 'es'          # es | classical_es | step_track (baseline_controller in es_controller's slot)
    connect_timeout: float = CONNECT_TIMEOUT
    pin: str = 'auto'               # auto | off: CPU affinity of the nodes (see cpu_layout)
    record: bool = True             # False: no bag_recorder, no bag (--no-record)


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


# --------------------------------------------------------------------------
# Parameters
# --------------------------------------------------------------------------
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
        # lockstep: the controller keeps time by the sample count and nothing recorded reads /clock, but
        # every tick wakes each use_sim_time node and the static source publishes on each.  Every 10th
        # sample ran the paper run 8-15 % slower than every 1000th; at every 250th, a traced paper run
        # still stalled 1-3 ms on most ticks (the source's turn, on the plant's CPU).  Every 1000th
        # keeps the diagnostics' sim-time stamps moving between their 1 Hz (wall) messages down to a
        # real-time factor of 2.  (With source_sync the source answers every tick; realtime
        # controllers tick on the sim clock.)
        'clock_every': LOCKSTEP_CLOCK_EVERY if mode == 'lockstep' and not per_tick else 1,
        'busy_wait': LOCKSTEP_BUSY_WAIT if mode == 'lockstep' and poll else 0.0,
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
    es = scn.es
    controller = {
        'k1': float(es.k1), 'k2': float(es.k2), 'epsilon': float(es.epsilon), 'p0': float(es.p0),
        'dither': es.dither, 'max_torque': _float_list(es.max_torque), 'rate_hz': float(scn.rate_hz),
        'trigger': 'sample' if mode == 'lockstep' else 'timer', 'use_sim_time': True,
        # lockstep: ~/state (h, phase, dither, torque) is a function of the recorded power and commands
        # and the sample count, and its delivery cost a fifth of a step; -p es_controller.publish_state:=true
        'publish_state': mode != 'lockstep',
        'busy_wait': (LOCKSTEP_BUSY_WAIT if mode == 'lockstep' else REALTIME_BUSY_WAIT) if poll else 0.0,
    }
    if 'p_min' in node_param_names('es_controller') and math.isfinite(es.p_min):
        controller['p_min'] = float(es.p_min)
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
    if beacon.active:
        source.update(fading_depth_db=float(beacon.fading_depth_db), fading_corr_time=float(beacon.fading_corr_time),
                      dropouts=json.dumps([list(row) for row in beacon.dropouts]))
    return {'signal_source': source, 'es_controller': controller, 'plant_simulator': plant}


def cpu_layout(mode: str, pin: str, available: set[int] | None = None) -> dict[str, set[int]]:
    """CPU affinity per node for ``pin`` = ``auto`` (empty: no pinning).

    Lockstep is a strict ping-pong between plant_simulator and es_controller,
    and both poll for the other's message (``busy_wait``, yielding between
    polls).  Each gets a CPU of its own, so the waiting side stays on a warm,
    running CPU: a sleeping one comes back with cold caches and, in a VM, on a
    halted vCPU that the hypervisor must wake for every message.  The source
    and the recorder share the plant's CPU, which idles while the controller
    works (it polls, yielding, meanwhile).  Measured on the 2-CPU VM (paper
    run, 20 s, interleaved, medians of 3; docs/nodes.md): without the
    recorder 8.5x (pair on one CPU, sleeping) -> 11.8x (polling, unpinned)
    -> 13.3x (polling, a CPU each); recorded 7.1x (polling, unpinned) ->
    8.7-8.8x (a CPU each).  Polling with the pair on one CPU ran at 5.3x (a
    yield does not hand over as promptly as a sleep), so with a single CPU
    run_sil leaves ``busy_wait`` at 0.

    Realtime: es_controller gets a CPU of its own, as a control loop does on a
    gimbal computer (``taskset``/``isolcpus``), so the plant, the source and
    the recorder never preempt its ticks.
    """
    if pin == 'off':
        return {}
    if pin != 'auto':
        raise ConfigError(f'pin {pin!r} is unknown; allowed: auto, off')
    cpus = sorted(available if available is not None else os.sched_getaffinity(0))
    if len(cpus) < 2:
        return {}
    first, rest = {cpus[0]}, set(cpus[1:])
    if mode == 'lockstep':
        second = {cpus[1]}
        others = first | set(cpus[2:])
        return {'plant_simulator': first, 'es_controller': second, 'signal_source': others, RECORDER: others}
    return {'es_controller': first, 'plant_simulator': rest, 'signal_source': rest, RECORDER: rest}


def write_params_file(path: Path, node: str, params: dict[str, Any]) -> Path:
    path.write_text(yaml.safe_dump({node: {'ros__parameters': _nested(params)}}, sort_keys=False,
                                   allow_unicode=True))
    return path


def default_out(scenario: str, posture: str) -> Path:
    stamp = datetime.now().strftime('%Y%m%d-%H%M%S')
    return Path('bags') / f'{Path(scenario).stem}_{posture}_{stamp}'


def recorder_available() -> bool:
    return (Path(__file__).parent / 'nodes' / 'bag_recorder.py').is_file()


# --------------------------------------------------------------------------
# The monitor: an rclpy node in this process, in the graph's domain
# --------------------------------------------------------------------------
class Monitor:
    def __init__(self, domain_id: int) -> None:
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        os.environ.pop('ROS_LOCALHOST_ONLY', None)
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        self.rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id, signal_handler_options=_no_signals())
        self.node = rclpy.create_node('antenna_es_run', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.plant_status: dict[str, str] = {}
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 50)

    def _on_diag(self, msg: Any) -> None:
        for st in msg.status:
            if st.hardware_id.endswith('/plant_simulator') or st.hardware_id == 'plant_simulator':
                self.plant_status = {kv.key: kv.value for kv in st.values}
                self.plant_status['_message'] = st.message

    def spin(self, seconds: float) -> None:
        self.executor.spin_once(timeout_sec=seconds)

    def subscribers(self, topic: str) -> set[str]:
        return {info.node_name for info in self.node.get_subscriptions_info_by_topic(topic)}

    def set_parameter(self, node: str, name: str, value: Any, timeout: float) -> None:
        from rclpy.parameter import Parameter
        from rclpy.parameter_client import AsyncParameterClient
        client = AsyncParameterClient(self.node, node)
        if not client.wait_for_services(timeout_sec=timeout):
            raise NodeFailed(f'{node} offers no parameter services after {timeout:g} s')
        future = client.set_parameters([Parameter(name, value=value)])
        deadline = time.monotonic() + timeout
        while not future.done():
            if time.monotonic() > deadline:
                raise NodeFailed(f'{node} did not answer setting {name} within {timeout:g} s')
            self.executor.spin_once(timeout_sec=0.05)
        result = future.result().results[0]
        if not result.successful:
            raise NodeFailed(f'{node} refused {name} = {value!r}: {result.reason}')

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)


def _no_signals() -> Any:
    from rclpy.signals import SignalHandlerOptions
    return SignalHandlerOptions.NO


# --------------------------------------------------------------------------
# The run
# --------------------------------------------------------------------------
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


def run_sil(cfg: RunConfig, progress: TextIO | None = sys.stderr,
            on_graph: Callable[[Graph], None] | None = None) -> RunResult:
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
    # Polling needs CPUs to poll on: one CPU would put a poller beside the peer it waits for (lockstep:
    # 5.3x against 8.5x sleeping, see cpu_layout), and the realtime controller polls only on its own CPU.
    poll = len(os.sched_getaffinity(0)) >= 2 and (mode == 'lockstep' or 'es_controller' in layout)
    params = node_parameters(scn, theta0, mode, duration, poll)
    from antenna_es.core.baselines import BASELINES
    if cfg.controller not in ('es',) + BASELINES:
        raise ConfigError(f'controller {cfg.controller!r} is unknown; allowed: es, {", ".join(BASELINES)}')
    if cfg.controller != 'es':           # same slot, topics and safety; the law reads the encoders
        params['es_controller'].update({'controller': cfg.controller, 'power_model': scn.power.model,
                                        'beamwidth': float(scn.power.beamwidth) if scn.power.model != 'paper'
                                        else 0.0})
    overrides: dict[str, dict[str, Any]] = {}
    for text in cfg.overrides:
        node, name, value = parse_override(text)
        params[node][name] = value
        overrides.setdefault(node, {})[name] = value
    if not cfg.record and cfg.out is not None:
        raise ConfigError(f'--out {cfg.out} names the bag to write and --no-record writes none; give one of them')
    out = cfg.out if cfg.out is not None else default_out(cfg.scenario, posture)
    record = cfg.record and recorder_available()
    if mode == 'lockstep':
        # the readers this run starts are matched before the first volatile sample and answer: a graph
        # may list a reader before the writer has matched it (a bag once lacked t = 0).  The plant's
        # power goes to the controller and the recorder, its joint states to the recorder and a
        # baseline; the controller's commands to the plant and the recorder, its ~/state to the recorder
        rec = int(record)
        readers = {'plant_simulator': [1 + rec, rec + int(cfg.controller != 'es')],
                   'es_controller': [1 + rec, rec if params['es_controller']['publish_state'] else 0]}
        for node, counts in readers.items():
            if 'wait_subscribers' not in overrides.get(node, {}):
                params[node]['wait_subscribers'] = counts
    if record:
        if out.exists():
            raise ConfigError(f'{out} exists already; not overwriting (choose another --out)')
        if not out.parent.exists():
            out.parent.mkdir(parents=True, exist_ok=True)
    log_dir = Path(tempfile.mkdtemp(prefix='antenna_es_run_'))
    domain = os.environ.get('ROS_DOMAIN_ID')
    graph = Graph(domain_id=int(domain) if domain not in (None, '') else None, log_dir=log_dir)
    monitor: Monitor | None = None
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
        }
        if scn.power.model != 'paper':          # for analyze without the scenario: θ3dB, rad
            custom['beamwidth'] = repr(float(scn.power.beamwidth))
        if record:
            rfile = write_params_file(log_dir / f'{RECORDER}.yaml', RECORDER, {
                'output': str(out.resolve()), 'topics': list(RECORD_TOPICS), 'custom_data': json.dumps(custom)})
            graph.add(RECORDER, ['--params-file', str(rfile)], cpus=layout.get(RECORDER))
        for node in NODES:
            pfile = write_params_file(log_dir / f'{node}.yaml', node, params[node])
            exe = 'baseline_controller' if node == 'es_controller' and cfg.controller != 'es' else node
            graph.add(exe, ['--params-file', str(pfile)], name=node, cpus=layout.get(node))
        say(f'antenna-es run: scenario {scn.name}, posture {posture} θ0 = ({theta0[0]:.4f}, {theta0[1]:.4f}) rad, '
            f'{duration:g} s {mode}, ROS domain {graph.domain_id}; logs in {log_dir}')
        if layout:
            say('CPU pinning: ' + ', '.join(f'{n} on {",".join(map(str, sorted(c)))}' for n, c in layout.items()
                                            if n in NODES or record) + ' (--pin off: none)')
        if not cfg.record:
            say('note: --no-record: this run records nothing (no bag, no metrics)')
        elif not record:
            say('note: antenna_es.nodes.bag_recorder is not installed: this run records nothing')
        graph.start()
        if on_graph is not None:
            on_graph(graph)
        monitor = Monitor(graph.domain_id)
        # -- connect --------------------------------------------------------
        deadline = time.monotonic() + cfg.connect_timeout
        needs = {'/received_power': {'es_controller'}, '/effort_controller/commands': {'plant_simulator'},
                 '/signal_source/direction': {'plant_simulator'}}
        if record:
            for topic in RECORD_TOPICS:
                if topic == '/es_controller/state' and not params['es_controller'].get('publish_state', True):
                    continue                            # nothing publishes it: nothing to subscribe to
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
            monitor.spin(0.05)
        monitor.set_parameter('plant_simulator', 'paused', False, timeout=10.0)
        wall0 = time.monotonic()
        say('connected; simulating')
        # -- run ------------------------------------------------------------
        plant = graph.nodes['plant_simulator']
        last_print, last_line = time.monotonic(), ''
        last_t, last_progress = -1.0, time.monotonic()
        while plant.poll() is None:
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
            if now - last_print >= 1.0 and monitor.plant_status:
                line = _progress_line(monitor.plant_status, duration)
                if line != last_line:           # the plant's status comes about once a second too
                    say(line)
                    last_line, last_print = line, now
        wall = time.monotonic() - wall0
        if plant.returncode != 0:
            raise _fail(plant, 'during the run')
        final = dict(monitor.plant_status)
        monitor.spin(0.0)
        # -- stop -----------------------------------------------------------
        codes = {'plant_simulator': plant.returncode}
        for name in ('es_controller', 'signal_source', RECORDER):
            proc = graph.nodes.get(name)
            if proc is not None:
                codes[name] = proc.stop(signal.SIGINT, STOP_TIMEOUT)
        bad = {n: c for n, c in codes.items() if c != 0}
        if bad:
            details = '\n'.join(f'{n} (exit {c}):\n{_error_reason(graph.nodes[n])}' for n, c in bad.items())
            raise NodeFailed(f'node(s) did not stop cleanly: {details}\n(logs: {log_dir})')
        plant_line = next((ln for ln in reversed(plant.output().splitlines()) if 'finished:' in ln), None)
        rtf = None
        m = re.search(r'real-time factor ([0-9.]+)', plant_line or '')
        if m:
            rtf = float(m.group(1))
        elif final.get('real_time_factor', 'n/a') != 'n/a':
            rtf = float(final['real_time_factor'])
        metrics, counts = None, {}
        if record:
            metrics, counts = _bag_summary(out)
        return RunResult(out if record else None, log_dir, duration, wall, rtf, codes, metrics, counts,
                         plant_line.split(']: ', 1)[-1] if plant_line else None)
    finally:
        if monitor is not None:
            monitor.close()
        if any(n.alive for n in graph.nodes.values()):
            try:
                graph.stop(signal.SIGINT, timeout=5.0)
            except Exception:        # noqa: BLE001 - never mask the original error
                pass
        graph.close()


def _bag_summary(out: Path) -> tuple[dict[str, Any] | None, dict[str, int]]:
    from antenna_es.analysis.bag_adapter import load_run
    from antenna_es.analysis.report import run_metrics
    try:
        run = load_run(out)
        counts = {name: info.message_count for name, info in run.topics.items()}
        metrics, _ = run_metrics(run)
    except AntennaEsError as exc:
        print(f'warning: cannot analyse {out}: {exc}', file=sys.stderr)
        return None, {}
    return metrics, counts


def format_summary(res: RunResult) -> str:
    lines = []
    rtf = f'{res.real_time_factor:.2f}' if res.real_time_factor is not None else 'n/a'
    lines.append(f'simulated {res.sim_time:g} s in {res.wall_time:.1f} s wall: real-time factor {rtf}')
    m = res.metrics
    if m:
        err = m.get('final_error_rad') or [math.nan, math.nan]
        lines.append(f'final error |θ − θd| = {m["final_error_norm_rad"]:.4g} rad '
                     f'(θ1 {err[0]:+.4g}, θ2 {err[1]:+.4g}; mean of the last {m["window_s"]:g} s)')
        conv = m.get('convergence_time_s')
        tol = m.get('tol_rad', 0.05)
        lines.append(f'convergence (|θ − θd| <= {tol:g} rad from then on): '
                     + (f'{conv:.2f} s' if conv is not None else 'not reached'))
    if res.topic_counts:
        lines.append('messages: ' + ', '.join(f'{t} {n}' for t, n in sorted(res.topic_counts.items())))
    if res.out is not None:
        lines.append(f'bag: {res.out}')
    else:
        lines.append('bag: none (no recorder installed)')
    lines.append(f'logs: {res.log_dir}')
    return '\n'.join(lines)
