"""``antenna-es analyze`` logic: bags → metrics table, ``analysis.json``, figures, CSVs.

Metrics come from :mod:`antenna_es.analysis.metrics` on the arrays
:mod:`antenna_es.analysis.bag_adapter` builds; figures from
:mod:`antenna_es.analysis.figures` (plus the pointing error α(t) drawn here).
Nothing is overwritten without ``force``, and nothing is ever written inside a bag.
"""
from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from antenna_es.analysis.bag_adapter import Given, RunData, load_run, topic_file_stem
from antenna_es.analysis.metrics import (
    POWER_LOSS_KEYS,
    SOURCE_KEYS,
    AnalysisError,
    format_table,
    latency_stats,
    rate_stats,
    summarize,
    topic_stats,
)
from antenna_es.errors import AntennaEsError

__all__ = ['ANALYSIS_FILE', 'FIGURES', 'OutputExistsError', 'analyze', 'format_report', 'write_csv']

ANALYSIS_FILE = 'analysis.json'
#: Every figure analyze may write; one needing what no run has (a source, dB power) is left out.
FIGURES = ('error_trajectories.png', 'sphere_paths.png', 'power_and_torque.png', 'pointing_error.png',
           'power_loss.png')
#: The figures that need the source direction.
SOURCE_FIGURES = ('error_trajectories.png', 'pointing_error.png')
#: Figures draw at most this many points per run (longer runs are decimated by stride).
MAX_PLOT_POINTS = 50_000
#: Points of the α(t) series stored in analysis.json for a moving source.
SERIES_POINTS = 200


class OutputExistsError(AntennaEsError):
    """The output would overwrite earlier results (or land inside a bag)."""


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, (np.floating, float)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, Path):
        return str(value)
    return value


def _unique_names(paths: Sequence[Path]) -> list[str]:
    names: list[str] = []
    for p in paths:
        base = p.stem if p.is_file() else p.resolve().name
        name, k = base, 2
        while name in names:
            name, k = f'{base}_{k}', k + 1
        names.append(name)
    return names


def _is_bag_dir(path: Path) -> bool:
    return (path / 'metadata.yaml').is_file() or any(path.glob('*.mcap'))


def check_output(out: Path, bags: Sequence[Path], files: Sequence[str], force: bool) -> None:
    """Refuse an ``out`` inside a bag directory, or one holding earlier results (unless ``force``)."""
    out_r = out.resolve()
    for bag in bags:
        bag_dir = (bag.parent if bag.is_file() else bag).resolve()
        if bag.is_dir() and (out_r == bag_dir or bag_dir in out_r.parents):
            raise OutputExistsError(f'--out {out} is inside bag {bag}; choose a directory outside the bag')
    if out.is_dir() and _is_bag_dir(out):
        raise OutputExistsError(f'--out {out} is a bag directory; choose another directory')
    if not force:
        existing = [name for name in files if (out / name).exists()]
        if existing:
            raise OutputExistsError(f'{out / existing[0]} exists already, not overwriting '
                                    f'({len(existing)} earlier output file(s) in {out}); '
                                    f'pass --force or choose another --out')


def _decimate(n: int) -> slice:
    return slice(None, None, max(1, int(math.ceil(n / MAX_PLOT_POINTS))))


def _left_out(run: RunData, al: Any, m: dict[str, Any]) -> list[dict[str, Any]]:
    """What this run's report leaves out and why (the keys stay in the JSON, as None)."""
    out = []
    if al.source_dir is None:
        out.append({'what': 'the pointing figures (convergence time, θ − θd, α, pointing loss)',
                    'metrics': [k for k in SOURCE_KEYS if k in m], 'figures': list(SOURCE_FIGURES),
                    'reason': f'no source direction (the bag has no {run.topic_names["source"]} and no scenario '
                              f'in custom_data); pass --source TH1 TH2 or --scenario NAME'})
    if al.power is not None and run.power_unit_assumed:
        out.append({'what': 'the loss below the power peak', 'metrics': list(POWER_LOSS_KEYS),
                    'figures': ['power_loss.png'],
                    'reason': 'the power\'s unit is unknown (no scenario), taken as paper units: no loss in dB; '
                              'pass --power-unit dBm or --peak-dbm DBM for a receiver in dBm'})
    return out


def run_metrics(run: RunData) -> tuple[dict[str, Any], Any]:
    """Metrics of one run (a JSON-ready dict) and its aligned arrays."""
    al = run.aligned()
    if al.t.size < 2 or al.t[-1] <= al.t[0]:
        raise AnalysisError(f'{run.path}: fewer than two usable {run.topic_names["joint_states"]} samples '
                            f'spanning time; nothing to analyse')
    m = summarize(al.t, al.theta, al.source_theta, al.tau, al.power, unit=run.power_unit,
                  beamwidth=run.beamwidth, name=run.name, power_peak=run.power_peak)
    if not al.has_tau:
        for key in ('torque_rms_Nm', 'torque_peak_Nm', 'torque_rms_final_Nm'):
            m[key] = None
    m['bag'] = str(run.path)
    m['scenario'] = run.scenario.name if run.scenario is not None else run.custom_data.get('scenario_name')
    m['scenario_from'] = run.scenario_from
    m['trajectory_time'] = al.time_base
    m['message_count'] = run.message_count
    m['source_from'] = al.source_from
    m['source_moving'] = al.source_moving
    if al.source_moving:
        from antenna_es.analysis.metrics import pointing_error
        alpha = pointing_error(al.theta, al.source_dir)
        idx = np.unique(np.linspace(0, al.t.size - 1, min(SERIES_POINTS, al.t.size)).astype(int))
        m['pointing_error_series'] = {'t_s': al.t[idx], 'alpha_rad': alpha[idx],
                                      'source_theta_rad': al.source_theta[idx]}
    if al.modes is not None:
        m['modes'] = al.modes
    m['left_out'] = _left_out(run, al, m)
    m['notes'] = run.notes()
    m.update(timing_metrics(run))
    return _jsonable(m), al


WALL_SOURCE = 'log time (receive)'


def _usable_stamps(series: dict[str, np.ndarray]) -> np.ndarray | None:
    """Header stamps, s, if the messages have them and they are finite and not all equal."""
    st = series.get('stamp')
    if st is None or st.size == 0 or not np.all(np.isfinite(st)) or (st.size > 1 and st.max() <= st.min()):
        return None
    return st


def _row(topic: str, times: Any, nominal: float | None, time_base: str, source: str) -> dict[str, Any]:
    times = np.asarray(times if times is not None else [], dtype=float)
    row = topic_stats({topic: times}, {topic: nominal} if nominal and times.size >= 2 else None)[topic]
    row.update(time_base=time_base, time_source=source)
    return row


def _has_send_times(series: dict[str, np.ndarray]) -> bool:
    """Whether a topic's publish times are send times: set, and not copies of the receive times (a
    writer without them, e.g. rosbags', stores the log time twice)."""
    pub = series['publish_time']
    return bool(pub.size and np.all(pub > 0) and np.any(pub != series['log_time']))


def _send_keys(*series: dict[str, np.ndarray]) -> tuple[list[np.ndarray], str]:
    """The send (DDS source) times of each series, ns, if all have them, else the receive times."""
    if all(_has_send_times(s) for s in series):
        return [s['publish_time'] for s in series], 'publish time (sender)'
    return [s['log_time'] for s in series], WALL_SOURCE


def _is_exit_command(data: np.ndarray, times: np.ndarray, sample: np.ndarray | None,
                     nominal_period: float | None) -> bool:
    """Whether the last command is the controller's zero command on exit (es_controller.on_exit).

    Lockstep (``sample``: the power sample each command answers): a zero command for a sample that
    was answered already.  Otherwise: a zero command after a pause longer than 1.5 periods (the timer
    stopped with the sim clock before the node was stopped).
    """
    if data.shape[0] < 2 or not np.all(data[-1] == 0.0):
        return False
    if sample is not None:
        return bool(sample[-1] == sample[-2])
    return nominal_period is not None and bool(times[-1] - times[-2] > 1.5 * nominal_period)


def timing_metrics(run: RunData) -> dict[str, Any]:
    """``time_base``, per-topic ``topics``, ``controller`` and ``latency`` of one run.

    Lockstep bags (custom_data ``mode``) on simulated time, everything else on wall (receive or send)
    time; each row says which (``time_base`` 'sim' | 'wall', ``time_source``).  docs/analysis.md
    gives the rules.
    """
    out: dict[str, Any] = {'mode': run.mode, 'controller': None, 'latency': None}
    plant_rate = run.node_rate_hz('plant_simulator', 'sample_rate_hz')
    js = run.series.get(run.topic_names['joint_states'])
    js_stamp = _usable_stamps(js) if js is not None else None
    if plant_rate is None and js_stamp is not None and js_stamp.size > 1 and np.median(np.diff(js_stamp)) > 0:
        plant_rate = float(1.0 / np.median(np.diff(js_stamp)))
    sim = run.mode == 'lockstep' and js_stamp is not None and plant_rate is not None
    # the controller's rate: its parameter or the scenario's; in lockstep it is the plant's, while a
    # real gimbal's controller need not run at the joint states' rate (then its median period is used)
    ctrl_rate = run.node_rate_hz('es_controller', 'rate_hz') or (plant_rate if sim else None)
    out['time_base'] = 'sim' if sim else 'wall'
    topics = _sim_topics(run, js_stamp, plant_rate, ctrl_rate) if sim else _wall_topics(run, plant_rate, ctrl_rate)
    for name, info in run.topics.items():
        row = topics.setdefault(name, {'count': info.message_count})
        row['type'] = info.msgtype
        row['recorded_count'] = info.message_count
    if run.topic_names['mode'] in topics:        # published on change: a pause is no gap
        topics[run.topic_names['mode']].update(gaps=None, missing_estimate=None)
    out['topics'] = topics
    cmd_topic = run.topic_names['commands']
    crow = topics.get(cmd_topic)
    if crow is not None and crow.get('mean_rate_hz') is not None:
        out['controller'] = {'topic': cmd_topic, 'nominal_rate_hz': ctrl_rate, **crow.pop('_stats'),
                             'final_zero_command': crow['final_zero_command']}
        out['controller_rate_hz'] = out['controller']['mean_rate_hz']
        out['controller_jitter_s'] = out['controller']['jitter_std']
        out['controller_period_p99_error_s'] = out['controller']['period_p99_error']
    elif crow is not None:
        crow.pop('_stats', None)
    cmd, found = run.series.get(cmd_topic), run.power_series()
    power = found[1] if found is not None else None
    if cmd is not None and power is not None and power['publish_time'].size and cmd['publish_time'].size:
        # power-sample-to-command latency (wall clock; send times, else receive times): each command
        # against the latest sample before it; not the exit command, which answers no sample
        (p_key, c_key), key = _send_keys(power, cmd)
        n_cmd = c_key.size - int(bool(crow and crow.get('final_zero_command')))
        p_pub, c_pub = np.sort(p_key), c_key[:n_cmd]
        idx = np.searchsorted(p_pub, c_pub, side='right') - 1
        ok = idx >= 0
        if ok.sum() >= 2:
            lat = latency_stats((p_pub[idx[ok]] - run.start_ns) * 1e-9, (c_pub[ok] - run.start_ns) * 1e-9)
            out['latency'] = {'pairing': f'command {key} − latest power {key} before it',
                              'time_base': 'wall', 'time_source': key, **lat}
            out['latency_p50_s'], out['latency_p99_s'] = lat['p50'], lat['p99']
    out['receiver'] = _receiver(run, topics, sim)
    if out['receiver'] is not None:
        rx = out['receiver']
        out['receiver_rate_hz'], out['receiver_jitter_s'] = rx['mean_rate_hz'], rx['jitter_std']
        if rx['latency'] is not None:
            out['receiver_latency_p50_s'] = rx['latency']['p50']
            out['receiver_latency_p99_s'] = rx['latency']['p99']
    return out


def _receiver(run: RunData, topics: dict[str, dict[str, Any]], sim: bool) -> dict[str, Any] | None:
    """The receiver's figures: the power topic's rate and inter-arrival jitter (its topic row), and
    with a stamped receiver the sample age, receive (log) time − header stamp."""
    found = run.power_series()
    if found is None:
        return None
    topic = found[0]
    row = topics.get(topic, {})
    rx: dict[str, Any] = {'topic': topic, 'time_base': row.get('time_base'), 'time_source': row.get('time_source'),
                          **{k: row.get(k) for k in ('count', 'mean_rate_hz', 'jitter_std', 'max_gap', 'gaps',
                                                     'missing_estimate')},
                          'latency': None, 'latency_note': None}
    stamped_topic = run.topic_names['power_stamped']
    stamped = run.series.get(stamped_topic)
    if stamped is None or stamped['log_time'].size == 0:
        rx['latency_note'] = f'no {stamped_topic} (geometry_msgs/msg/PointStamped): the power is unstamped'
    elif sim:
        rx['latency_note'] = 'lockstep bag: the stamps are simulated time, the receive times wall time'
    elif _usable_stamps(stamped) is None or stamped['stamp_ns'].size < 2:
        rx['latency_note'] = f'{stamped_topic} carries no usable header stamps (zero, equal or non-finite)'
    else:
        age = latency_stats((stamped['stamp_ns'] - run.start_ns) * 1e-9, (stamped['log_time'] - run.start_ns) * 1e-9)
        rx['latency'] = {'topic': stamped_topic, 'pairing': 'receive (log) time − header stamp',
                         'time_base': 'wall', **age}
        if age['min'] < 0:
            rx['latency_note'] = 'negative ages: the stamping and the recording clocks differ'
    return rx


def _command_row(topic: str, data: np.ndarray, times: np.ndarray, sample: np.ndarray | None,
                 nominal: float | None, time_base: str, source: str) -> dict[str, Any]:
    """The command topic's row, the exit command left out of the statistics (and named).

    ``data``, ``times`` and ``sample`` in the controller's send order (a bag is in receive order)."""
    period = 1.0 / nominal if nominal else (float(np.median(np.diff(times))) if times.size > 2 else None)
    exit_cmd = times.size >= 2 and _is_exit_command(data, times, sample, period)
    used = times[:-1] if exit_cmd else times
    row = _row(topic, used, nominal, time_base, source)
    row['count'] = int(times.size)
    row['final_zero_command'] = bool(exit_cmd)
    row['_stats'] = None
    if used.size >= 2 and used.max() > used.min():
        row['_stats'] = {'time_base': time_base, 'time_source': source, **rate_stats(used, nominal)}
    return row


def _wall_topics(run: RunData, plant_rate: float | None, ctrl_rate: float | None) -> dict[str, dict[str, Any]]:
    """Realtime (or unknown mode): rate, jitter and gaps of every topic on its receive times (the
    commands on their send times).  A late delivery is no lost message, so ``missing_estimate``
    counts only what the header stamps (or, for the power, the joint states' count) show missing."""
    names = run.topic_names
    cmd_topic = names['commands']
    topics = {topic: _row(topic, times, None, 'wall', WALL_SOURCE) for topic, times in run.log_times.items()
              if topic != cmd_topic}
    cmd = run.series.get(cmd_topic)
    if cmd is not None:
        [send], source = _send_keys(cmd)
        order = np.argsort(send, kind='stable')
        topics[cmd_topic] = _command_row(cmd_topic, cmd['data'][order], (send[order] - run.start_ns) * 1e-9,
                                         None, ctrl_rate, 'wall', source)
    expected = None
    for topic, row in topics.items():
        series = run.series.get(topic)
        stamp = _usable_stamps(series) if series is not None else None
        row['missing_estimate'], row['missing_basis'] = None, None
        if stamp is not None and stamp.size >= 2:
            is_js = run.topics[topic].msgtype == 'sensor_msgs/msg/JointState'
            nominal = plant_rate if topic == names['joint_states'] else ctrl_rate if is_js else None   # ~/state
            row['missing_estimate'] = rate_stats(stamp, nominal)['missing_estimate']
            row['missing_basis'] = 'header stamp'
            if topic == names['joint_states']:
                expected = stamp.size + row['missing_estimate']
    power = topics.get(names['power'])
    # one power sample per joint state holds for the plant of `antenna-es run` (mode recorded), not
    # for a real receiver, which runs at its own rate
    if power is not None and expected is not None and run.mode is not None:
        power['missing_estimate'] = max(expected - power['count'], 0)
        power['missing_basis'] = f'count against {names["joint_states"]}'
    return topics


def _sim_topics(run: RunData, js_stamp: np.ndarray, plant_rate: float,
                ctrl_rate: float | None) -> dict[str, dict[str, Any]]:
    """Lockstep: each topic on simulated time (see docs/analysis.md, "Timing")."""
    names = run.topic_names
    js_topic, power_topic, cmd_topic = names['joint_states'], names['power'], names['commands']
    topics: dict[str, dict[str, Any]] = {}
    js_row = topics[js_topic] = _row(js_topic, js_stamp, plant_rate, 'sim', 'header stamp')
    # samples the plant took, from the stamps of the first and last joint state
    expected = int(round((js_stamp.max() - js_stamp.min()) * plant_rate)) + 1
    js_row['expected_samples'] = expected
    js_row['missing_estimate'] = max(expected - js_stamp.size, 0)
    power = run.series.get(power_topic)
    if power is not None:
        n = power['data'].shape[0]
        # the plant's k-th power message is sample k (it publishes one per step, and the controller
        # counts them the same way): t_k = k / sample_rate_hz; losses only show in the count
        row = topics[power_topic] = _row(power_topic, np.arange(n) / plant_rate, plant_rate, 'sim',
                                         f'sample index k / {plant_rate:g} Hz')
        row['gaps'] = None
        row['missing_estimate'] = max(expected - n, 0)
    cmd = run.series.get(cmd_topic)
    if cmd is not None:
        rate = ctrl_rate or plant_rate
        if power is not None and power['data'].shape[0]:
            # each command answers the latest power sample sent before it (lockstep is causal:
            # sample k, then command k, then sample k+1); t = that sample's k / rate_hz
            (p_key, c_key), key = _send_keys(power, cmd)
            order = np.argsort(c_key, kind='stable')
            sample = np.searchsorted(np.sort(p_key), c_key[order], side='right') - 1
            source = f'answered power sample k / {rate:g} Hz ({key})'
        else:
            order = np.arange(cmd['data'].shape[0])
            sample, source = order, f'message index k / {rate:g} Hz'
        row = topics[cmd_topic] = _command_row(cmd_topic, cmd['data'][order], sample / rate, sample, rate,
                                               'sim', source)
        answered = row['count'] - int(row['final_zero_command'])
        row['missing_estimate'] = max(expected - answered, 0)
        row['before_first_sample'] = int(np.count_nonzero(sample < 0))
        # two commands on one recorded sample: a power message the recording lost (or a double answer)
        answers = sample[:answered]
        row['duplicates'] = int(answers.size - np.unique(answers).size)
    for topic, info in run.topics.items():
        if topic in topics:
            continue
        series = run.series.get(topic)
        if series is None:
            # not a sample stream (e.g. /diagnostics: each node's wall-clock timer): wall times, no gaps
            row = topics[topic] = _row(topic, run.log_times.get(topic), None, 'wall', WALL_SOURCE)
            row['gaps'] = row['missing_estimate'] = None
            continue
        stamp = _usable_stamps(series)
        if stamp is not None:
            nominal = ctrl_rate if info.msgtype == 'sensor_msgs/msg/JointState' else None   # ~/state
            topics[topic] = _row(topic, stamp, nominal, 'sim', 'header stamp')
            continue
        # unstamped: the stamp of the latest joint state sent before it (within one sample period)
        (j_key, s_key), key = _send_keys(run.series[js_topic], series)
        order = np.argsort(j_key, kind='stable')
        idx = np.searchsorted(j_key[order], s_key, side='right') - 1
        topics[topic] = _row(topic, js_stamp[order][np.maximum(idx, 0)], None, 'sim',
                             f'stamp of the latest {js_topic} sent before it ({key})')
    return topics


def _pointing_figure(aligned: dict[str, Any], beamwidths: dict[str, float | None], out: Path) -> Path:
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib.figure import Figure

    from antenna_es.analysis.figures import run_color
    from antenna_es.analysis.metrics import pointing_error
    fig = Figure(figsize=(7.0, 3.6))
    ax = fig.add_subplot()
    for i, (name, al) in enumerate(aligned.items()):
        if al.source_dir is None:
            continue
        s = _decimate(al.t.size)
        alpha = pointing_error(al.theta[s], al.source_dir[s])
        ax.plot(al.t[s], alpha, color=run_color(name, i), linewidth=1.2, label=name)
        bw = beamwidths.get(name)
        if bw:
            ax.axhline(bw / 2, color=run_color(name, i), linestyle=':', linewidth=0.8,
                       label=f'{name}: θ3dB/2 (−3 dB)')
    ax.set_yscale('log')
    ax.set_xlabel('time (s)')
    ax.set_ylabel('pointing error α (rad)')
    ax.grid(True, which='both', alpha=0.3)
    ax.legend(loc='upper right', fontsize='small')
    ax.set_title('Angle between boresight and source over time')
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    return out


def write_figures(runs: Sequence[RunData], aligned: dict[str, Any], out: Path,
                  peaks: dict[str, float | None] | None = None) -> list[Path]:
    """The comparison figures, every run overlaid (names from the bags).  Runs without a source
    direction are left out of the error and pointing figures (not written if no run has one), and
    ``peaks`` (run name → the power peak, dB units only) gives the loss figure."""
    from antenna_es.analysis import figures as fig
    paths = []
    dec = {name: _decimate(al.t.size) for name, al in aligned.items()}
    with_source = {n: al for n, al in aligned.items() if al.source_dir is not None}
    if with_source:
        paths.append(fig.error_trajectories(
            {n: (al.t[dec[n]], (al.theta - al.source_theta)[dec[n]]) for n, al in with_source.items()},
            out / FIGURES[0], title='Error trajectories θ − θd'))
    target = None
    if with_source:
        name, first = next(iter(with_source.items()))
        target = first.source_theta[dec[name]] if first.source_moving else first.source_theta[0]
    paths.append(fig.sphere_paths({n: al.theta[dec[n]] for n, al in aligned.items()}, target, out / FIGURES[1],
                                  title='Attitude paths b(θ(t)) on S²' + (' and the source' if with_source else '')))
    with_power = {n: {'t': al.t[dec[n]], 'power': al.power[dec[n]], 'tau': al.tau[dec[n]]}
                  for n, al in aligned.items() if al.power is not None}
    if with_power:
        units = {r.power_unit for r in runs}
        modes = {n: aligned[n].modes['intervals'] for n in with_power if aligned[n].modes is not None}
        paths.append(fig.power_and_torque(with_power, out / FIGURES[2], unit=units.pop() if len(units) == 1
                                          else 'mixed', modes=modes or None))
    if with_source:
        paths.append(_pointing_figure(aligned, {r.name: r.beamwidth for r in runs}, out / FIGURES[3]))
    losses = {n: (al.t[dec[n]], peaks[n] - al.power[dec[n]]) for n, al in aligned.items()
              if al.power is not None and (peaks or {}).get(n) is not None}
    if losses:
        paths.append(fig.power_loss(losses, out / FIGURES[4]))
    return paths


_CSV_FIELDS = {
    'std_msgs/msg/Float64': [('data', 'data')],
    'std_msgs/msg/Float64MultiArray': [('data', 'data')],
    'sensor_msgs/msg/JointState': [('stamp', 'stamp'), ('position', 'position'), ('velocity', 'velocity'),
                                   ('effort', 'effort')],
    'geometry_msgs/msg/Vector3Stamped': [('stamp', 'stamp'), ('vector', ('x', 'y', 'z'))],
    'geometry_msgs/msg/PointStamped': [('stamp', 'stamp'), ('point', ('x', 'y', 'z'))],
    'rosgraph_msgs/msg/Clock': [('clock', 'clock')],
}


def write_csv(run: RunData, out_dir: Path) -> list[Path]:
    """One CSV per decodable topic: ``t`` (s from the bag start, log time), ``log_time_ns``,
    ``publish_time_ns``, then the fields flattened (``position_0``, ``position_1``, ...)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for topic, series in run.series.items():
        msgtype = run.topics[topic].msgtype
        n = series['log_time'].size
        header = ['t', 'log_time_ns', 'publish_time_ns']
        columns: list[np.ndarray] = [(series['log_time'] - run.start_ns) * 1e-9]
        fmts = ['%.9f', '%d', '%d']
        for key, label in _CSV_FIELDS.get(msgtype, []):
            arr = np.asarray(series[key], dtype=float)
            if arr.ndim == 1:
                header.append(label)
                columns.append(arr)
                fmts.append('%.17g')
            else:
                labels = list(label) if isinstance(label, tuple) else [f'{label}_{j}' for j in range(arr.shape[1])]
                header.extend(labels)
                columns.extend(arr[:, j] for j in range(arr.shape[1]))
                fmts.extend(['%.17g'] * arr.shape[1])
        path = out_dir / f'{topic_file_stem(topic)}.csv'
        with open(path, 'w') as fh:
            fh.write(','.join(header) + '\n')
            if n:
                table = np.empty((n, len(header)), dtype=object)     # keeps int64 ns exact
                for j, col in enumerate([columns[0], series['log_time'], series['publish_time'], *columns[1:]]):
                    table[:, j] = col
                np.savetxt(fh, table, delimiter=',', fmt=fmts)
        written.append(path)
    return written


def analyze(bags: Sequence[str | Path], out: Path, csv: bool = False, figures: bool = True,
            force: bool = False, given: Given | None = None) -> dict[str, Any]:
    """Analyse ``bags``; write ``out/analysis.json`` (+ figures, CSVs); return the JSON dict.

    ``given``: what bags lacking it should assume (the source, scenario, power unit or peak;
    :class:`~antenna_es.analysis.bag_adapter.Given`)."""
    paths = [Path(b) for b in bags]
    names = _unique_names(paths)
    planned = [ANALYSIS_FILE] + (list(FIGURES) if figures else []) + (names if csv else [])
    check_output(out, paths, planned, force)
    start = time.perf_counter()
    runs = [load_run(p, name=n, given=given) for p, n in zip(paths, names)]
    load_s = time.perf_counter() - start
    decode_s = sum(r.decode_s for r in runs)
    total = sum(r.message_count for r in runs)
    rows, aligned = [], {}
    for run in runs:
        row, al = run_metrics(run)
        rows.append(row)
        aligned[run.name] = al
    result: dict[str, Any] = {
        'bags': rows,
        # seconds: decoding the messages into arrays; load_seconds: also opening, scenario, imports
        'decode': {'messages': total, 'seconds': decode_s, 'load_seconds': load_s,
                   'messages_per_s': total / decode_s if decode_s > 0 else None},
    }
    out.mkdir(parents=True, exist_ok=True)
    if figures:
        peaks = {row['name']: row.get('power_peak') for row in rows}
        result['figures'] = [str(p) for p in write_figures(runs, aligned, out, peaks)]
    if csv:
        result['csv'] = {run.name: [str(p) for p in write_csv(run, out / run.name)] for run in runs}
    text = json.dumps(_jsonable(result), indent=2, allow_nan=False) + '\n'
    (out / ANALYSIS_FILE).write_text(text)
    return result


TABLE = [
    ('name', 'bag'),
    ('duration_s', 'T (s)', '{:.3g}'),
    ('convergence_time_s', 't_conv (s)', '{:.3g}'),
    ('final_error_rad', 'final θe (rad)', '{:+.4f}'),
    ('rms_error_rad', 'RMS θe (rad)', '{:.4f}'),
    ('pointing_error_final_rad', 'α final (rad)', '{:.4f}'),
    ('pointing_loss_final_db', 'loss (dB)', '{:.3g}'),
    ('time_within_bw_over_10', '≤θ3dB/10', '{:.1%}'),
    ('time_within_bw_over_2', '≤θ3dB/2', '{:.1%}'),
    ('power_final', 'P final', '{:.4g}'),
    ('power_loss_final_db', 'P loss (dB)', '{:.3g}'),
    ('torque_rms_Nm', 'τ RMS (N·m)', '{:.3g}'),
    ('torque_peak_Nm', 'τ peak (N·m)', '{:.3g}'),
    ('time_base', 'time'),
    ('controller_rate_hz', 'rate (Hz)', '{:.1f}'),
    ('controller_jitter_s', 'jitter (s)', '{:.2g}'),
    ('controller_period_p99_error_s', 'p99 period err (s)', '{:.2g}'),
    ('latency_p50_s', 'latency p50 (s)', '{:.2g}'),
    ('latency_p99_s', 'latency p99 (s)', '{:.2g}'),
    ('receiver_rate_hz', 'rx rate (Hz)', '{:.1f}'),
    ('receiver_jitter_s', 'rx jitter (s)', '{:.2g}'),
    ('receiver_latency_p50_s', 'rx age p50 (s)', '{:.2g}'),
    ('message_count', 'msgs'),
]


def _topic_note(st: dict[str, Any]) -> str:
    notes = []
    if st.get('final_zero_command'):
        notes.append(f'{st["count"] - 1} + the zero command on exit')
    if st.get('missing_estimate'):
        notes.append(f'{st["missing_estimate"]} missing')
    wall = st.get('time_base') == 'wall'
    if st.get('gaps'):
        notes.append(f'{st["gaps"]} {"wall " if wall else ""}gaps')
    if wall and st.get('row_base') != 'wall':
        notes.append('wall')
    return f' ({", ".join(notes)})' if notes else ''


def format_report(result: dict[str, Any]) -> str:
    """The short table ``antenna-es analyze`` prints, plus per-topic counts, gaps and missing samples
    (each line says its time base: sim for lockstep bags, wall otherwise)."""
    lines = [format_table(result['bags'], TABLE)]
    for row in result['bags']:
        base = row.get('time_base', 'wall')
        parts = [f'{topic} {st["count"]}' + _topic_note({**st, 'row_base': base})
                 for topic, st in row['topics'].items()]
        mode = row.get('mode') or 'mode unknown'
        lines.append(f'{row["name"]} ({mode}, {base} time): ' + ', '.join(parts))
        if (row.get('source_from') or '').startswith('--'):
            lines.append(f'{row["name"]}: source from {row["source_from"]}')
        for item in row.get('left_out') or []:
            lines.append(f'{row["name"]}: left out {item["what"]} and {", ".join(item["figures"])}: '
                         f'{item["reason"]}')
        if row.get('modes'):
            md = row['modes']
            spent = ', '.join(f'{k} {v:.3g} s' for k, v in md['time_in_mode_s'].items())
            lines.append(f'{row["name"]}: modes ({md["topic"]}): {spent}; {md["switch_count"]} switch(es)'
                         + ''.join(f', {s["t_s"]:.3g} s {s["from"]}→{s["to"]}' for s in md['switches'][:8])
                         + (' ...' if md['switch_count'] > 8 else ''))
        for note in row.get('notes') or []:
            lines.append(f'{row["name"]}: {note}')
    d = result['decode']
    if d.get('messages_per_s'):
        lines.append(f'decoded {d["messages"]} messages in {d["seconds"]:.3f} s '
                     f'({d["messages_per_s"]:.3g} msgs/s)')
    return '\n'.join(lines)
