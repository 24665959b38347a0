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

from antenna_es.analysis.bag_adapter import RunData, load_run, topic_file_stem
from antenna_es.analysis.metrics import (AnalysisError, format_table, latency_stats, rate_stats, summarize,
                                         topic_stats)
from antenna_es.errors import AntennaEsError

__all__ = ['ANALYSIS_FILE', 'FIGURES', 'OutputExistsError', 'analyze', 'format_report', 'write_csv']

ANALYSIS_FILE = 'analysis.json'
FIGURES = ('error_trajectories.png', 'sphere_paths.png', 'power_and_torque.png', 'pointing_error.png')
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


def run_metrics(run: RunData) -> tuple[dict[str, Any], Any]:
    """Metrics of one run (a JSON-ready dict) and its aligned arrays."""
    al = run.aligned()
    if al.t.size < 2 or al.t[-1] <= al.t[0]:
        raise AnalysisError(f'{run.path}: fewer than two usable {run.topic_names["joint_states"]} samples '
                            f'spanning time; nothing to analyse')
    m = summarize(al.t, al.theta, al.source_theta, al.tau, al.power, unit=run.power_unit,
                  beamwidth=run.beamwidth, name=run.name)
    if not al.has_tau:
        for key in ('torque_rms_Nm', 'torque_peak_Nm', 'torque_rms_final_Nm'):
            m[key] = None
    m['bag'] = str(run.path)
    m['scenario'] = run.scenario.name if run.scenario is not None else run.custom_data.get('scenario_name')
    m['time_base'] = al.time_base
    m['message_count'] = run.message_count
    m['source_moving'] = al.source_moving
    if al.source_moving:
        from antenna_es.analysis.metrics import pointing_error
        alpha = pointing_error(al.theta, al.source_dir)
        idx = np.unique(np.linspace(0, al.t.size - 1, min(SERIES_POINTS, al.t.size)).astype(int))
        m['pointing_error_series'] = {'t_s': al.t[idx], 'alpha_rad': alpha[idx],
                                      'source_theta_rad': al.source_theta[idx]}
    cmd_topic = run.topic_names['commands']
    m['controller'] = None
    cmd_series = run.series.get(cmd_topic)
    # the controller's own send stamps (DDS source timestamps) when recorded, else receive times
    if cmd_series is not None and np.all(cmd_series['publish_time'] > 0):
        cmd_times, base = (cmd_series['publish_time'] - run.start_ns) * 1e-9, 'publish time (sender)'
    else:
        cmd_times, base = run.log_times.get(cmd_topic), 'log time (receive)'
    if cmd_times is not None and cmd_times.size >= 2 and cmd_times[-1] > cmd_times[0]:
        stats = rate_stats(cmd_times, run.nominal_rate_hz)
        m['controller'] = {'topic': cmd_topic, 'nominal_rate_hz': run.nominal_rate_hz, 'time_base': base,
                           **stats}
        m['controller_rate_hz'] = stats['mean_rate_hz']
        m['controller_jitter_s'] = stats['jitter_std']
        m['controller_period_p99_error_s'] = stats['period_p99_error']
    power_series = run.series.get(run.topic_names['power'])
    m['latency'] = None
    if cmd_series is not None and power_series is not None and power_series['publish_time'].size:
        # power-sample-to-command latency: each command against the latest sample sent before it
        p_pub, c_pub = np.sort(power_series['publish_time']), cmd_series['publish_time']
        idx = np.searchsorted(p_pub, c_pub, side='right') - 1
        ok = idx >= 0
        if ok.sum() >= 2:
            lat = latency_stats(p_pub[idx[ok]] * 1e-9, c_pub[ok] * 1e-9)
            m['latency'] = {'pairing': 'command publish time − latest power publish time before it', **lat}
            m['latency_p50_s'], m['latency_p99_s'] = lat['p50'], lat['p99']
    topics = topic_stats({k: v for k, v in run.log_times.items()})
    for name, info in run.topics.items():
        row = topics.setdefault(name, {'count': info.message_count})
        row['type'] = info.msgtype
        row['recorded_count'] = info.message_count
    m['topics'] = topics
    return _jsonable(m), al


def _pointing_figure(aligned: dict[str, Any], beamwidths: dict[str, float | None], out: Path) -> Path:
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib.figure import Figure

    from antenna_es.analysis.figures import run_color
    from antenna_es.analysis.metrics import pointing_error
    fig = Figure(figsize=(7.0, 3.6))
    ax = fig.add_subplot()
    for i, (name, al) in enumerate(aligned.items()):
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


def write_figures(runs: Sequence[RunData], aligned: dict[str, Any], out: Path) -> list[Path]:
    """The comparison figures, every run overlaid (names from the bags)."""
    from antenna_es.analysis import figures as fig
    paths = []
    dec = {name: _decimate(al.t.size) for name, al in aligned.items()}
    paths.append(fig.error_trajectories(
        {n: (al.t[dec[n]], (al.theta - al.source_theta)[dec[n]]) for n, al in aligned.items()},
        out / FIGURES[0], title='Error trajectories θ − θd'))
    first = next(iter(aligned.values()))
    target = first.source_theta[dec[next(iter(aligned))]] if first.source_moving else first.source_theta[0]
    paths.append(fig.sphere_paths({n: al.theta[dec[n]] for n, al in aligned.items()}, target,
                                  out / FIGURES[1], title='Attitude paths b(θ(t)) on S² and the source'))
    with_power = {n: {'t': al.t[dec[n]], 'power': al.power[dec[n]], 'tau': al.tau[dec[n]]}
                  for n, al in aligned.items() if al.power is not None}
    if with_power:
        units = {r.power_unit for r in runs}
        paths.append(fig.power_and_torque(with_power, out / FIGURES[2], unit=units.pop() if len(units) == 1
                                          else 'mixed'))
    paths.append(_pointing_figure(aligned, {r.name: r.beamwidth for r in runs}, out / FIGURES[3]))
    return paths


_CSV_FIELDS = {
    'std_msgs/msg/Float64': [('data', 'data')],
    'std_msgs/msg/Float64MultiArray': [('data', 'data')],
    'sensor_msgs/msg/JointState': [('stamp', 'stamp'), ('position', 'position'), ('velocity', 'velocity'),
                                   ('effort', 'effort')],
    'geometry_msgs/msg/Vector3Stamped': [('stamp', 'stamp'), ('vector', ('x', 'y', 'z'))],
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
            force: bool = False) -> dict[str, Any]:
    """Analyse ``bags``; write ``out/analysis.json`` (+ figures, CSVs); return the JSON dict."""
    paths = [Path(b) for b in bags]
    names = _unique_names(paths)
    planned = [ANALYSIS_FILE] + (list(FIGURES) if figures else []) + (names if csv else [])
    check_output(out, paths, planned, force)
    start = time.perf_counter()
    runs = [load_run(p, name=n) for p, n in zip(paths, names)]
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
        result['figures'] = [str(p) for p in write_figures(runs, aligned, out)]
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
    ('torque_rms_Nm', 'τ RMS (N·m)', '{:.3g}'),
    ('torque_peak_Nm', 'τ peak (N·m)', '{:.3g}'),
    ('controller_rate_hz', 'rate (Hz)', '{:.1f}'),
    ('controller_jitter_s', 'jitter (s)', '{:.2g}'),
    ('controller_period_p99_error_s', 'p99 period err (s)', '{:.2g}'),
    ('latency_p50_s', 'latency p50 (s)', '{:.2g}'),
    ('latency_p99_s', 'latency p99 (s)', '{:.2g}'),
    ('message_count', 'msgs'),
]


def format_report(result: dict[str, Any]) -> str:
    """The short table ``antenna-es analyze`` prints, plus per-topic counts and gaps."""
    lines = [format_table(result['bags'], TABLE)]
    for row in result['bags']:
        parts = []
        for topic, st in row['topics'].items():
            gaps = st.get('gaps')
            parts.append(f'{topic} {st["count"]}' + (f' ({gaps} gaps)' if gaps else ''))
        lines.append(f'{row["name"]}: ' + ', '.join(parts))
    d = result['decode']
    if d.get('messages_per_s'):
        lines.append(f'decoded {d["messages"]} messages in {d["seconds"]:.3f} s '
                     f'({d["messages_per_s"]:.3g} msgs/s)')
    return '\n'.join(lines)
