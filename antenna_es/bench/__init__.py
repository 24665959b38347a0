"""Benchmarks behind ``antenna-es bench``: each returns rows measured in one run.

A row: ``{'benchmark', 'figure', 'value', 'unit', 'baseline', 'baseline_label',
'ratio', 'goal', 'met'}``.  Baselines are measured in the same run, so the
ratios hold on a noisy shared machine.  New benchmarks register with
:func:`benchmark`.
"""
from __future__ import annotations

import platform
import sys
import time
from typing import Any, Callable

import numpy as np

Row = dict[str, Any]
REGISTRY: dict[str, Callable[[bool], list[Row]]] = {}


def benchmark(name: str):
    """Register ``fn(quick: bool) -> list[Row]`` under ``name``."""
    def wrap(fn):
        REGISTRY[name] = fn
        return fn
    return wrap


def row(benchmark: str, figure: str, value: float, unit: str, baseline: float | None, baseline_label: str,
        goal: str, met: bool | None) -> Row:
    ratio = None if not baseline else value / baseline
    return {'benchmark': benchmark, 'figure': figure, 'value': float(value), 'unit': unit,
            'baseline': None if baseline is None else float(baseline), 'baseline_label': baseline_label,
            'ratio': ratio, 'goal': goal, 'met': met}


def machine() -> dict[str, Any]:
    import os
    info = {'python': sys.version.split()[0], 'platform': platform.platform(), 'cpus': os.cpu_count()}
    try:
        with open('/proc/cpuinfo') as fh:
            info['cpu'] = next(line.split(':', 1)[1].strip() for line in fh if line.startswith('model name'))
    except (OSError, StopIteration):
        pass
    try:
        info['load_avg'] = os.getloadavg()
    except OSError:
        pass
    return info


@benchmark('batch')
def bench_batch(quick: bool) -> list[Row]:
    """Headless loop throughput: 10 000 postures in one batch vs one at a time (same code)."""
    from antenna_es.core.loop import simulate
    from antenna_es.core.scenario import load_scenario
    scn = load_scenario('paper')
    n = 2000 if quick else 10000
    duration = 0.5 if quick else 2.0
    theta0 = np.random.default_rng(0).uniform(-np.pi, np.pi, (n, 2))
    simulate(scn, theta0[:1000], duration=0.01)           # compile / warm up both kernels
    simulate(scn, theta0[0], duration=0.01)
    best = 0.0
    for _ in range(2 if quick else 3):
        t0 = time.perf_counter()
        res = simulate(scn, theta0, duration=duration, record_every=10**9)
        best = max(best, res.steps * n / (time.perf_counter() - t0))
    single_n = 5 if quick else 20
    t0 = time.perf_counter()
    steps = 0
    for i in range(single_n):
        steps += simulate(scn, theta0[i], duration=duration, record_every=10**9).steps
    single = steps / (time.perf_counter() - t0)
    return [row('batch headless loop', f'trajectory-steps/s (RK4 paper model, {n} postures, closed loop)',
                best, 'steps/s', single, 'one trajectory at a time, same code', '>= 1e7', best >= 1e7)]


def cpu_times(cpus: set[int] | None = None) -> tuple[int, int] | None:
    """(steal, total) jiffies from /proc/stat of all CPUs, or summed over ``cpus`` (None where there
    is no such reading)."""
    names = {'cpu'} if cpus is None else {f'cpu{c}' for c in cpus}
    steal = total = 0
    found = 0
    try:
        with open('/proc/stat') as fh:
            for line in fh:
                parts = line.split()
                if parts and parts[0] in names:
                    fields = [int(v) for v in parts[1:]]
                    steal += fields[7] if len(fields) > 7 else 0
                    total += sum(fields[:8])
                    found += 1
    except (OSError, ValueError):
        return None
    return (steal, total) if found == len(names) else None


def steal_percent(before: tuple[int, int] | None, after: tuple[int, int] | None) -> float | None:
    """Share of CPU time the hypervisor took between two :func:`cpu_times` readings, %."""
    if before is None or after is None or after[1] <= before[1]:
        return None
    return 100.0 * (after[0] - before[0]) / (after[1] - before[1])


def run(names: list[str] | None, quick: bool, progress: Callable[[str], None] = lambda s: None) -> dict:
    """Run the named benchmarks (all when None); return the JSON document.

    ``host_steal_percent``: for each benchmark, the CPU time the hypervisor
    took while it ran (/proc/stat); on a shared VM a slow row next to a high
    figure here is the host, not the code.
    """
    _load_plugins()
    chosen = list(REGISTRY) if not names else names
    host = machine()                                 # load average at the start, before our own load
    started = time.strftime('%Y-%m-%d %H:%M:%S %Z')
    rows: list[Row] = []
    steal: dict[str, float | None] = {}
    for name in chosen:
        progress(f'running {name} ...')
        t0 = time.perf_counter()
        c0 = cpu_times()
        rows += REGISTRY[name](quick)
        steal[name] = steal_percent(c0, cpu_times())
        extra = '' if steal[name] is None else f', host steal {steal[name]:.1f} %'
        progress(f'  {name}: {time.perf_counter() - t0:.1f} s{extra}')
    return {'date': started, 'quick': quick, 'machine': host, 'rows': rows, 'host_steal_percent': steal}


def _load_plugins() -> None:
    """Import the modules that register further benchmarks (bags, SIL graph)."""
    import importlib
    for module in ('antenna_es.bag.bench', 'antenna_es.analysis.bench', 'antenna_es.sil_bench',
                   'antenna_es.realtime_bench', 'antenna_es.memory_bench', 'antenna_es.bench.startup'):
        try:
            importlib.import_module(module)
        except ModuleNotFoundError as exc:
            if exc.name != module:
                raise


def format_rows(rows: list[Row]) -> str:
    def fmt(v):
        if v is None:
            return '-'
        return f'{v:.3g}' if isinstance(v, float) else str(v)
    header = f"{'benchmark':28} {'figure':58} {'value':>10} {'baseline':>10} {'ratio':>7} {'goal':>24} met"
    lines = [header]
    for r in rows:
        lines.append(f"{r['benchmark'][:28]:28} {r['figure'][:58]:58} {fmt(r['value']):>10} "
                     f"{fmt(r['baseline']):>10} {fmt(r['ratio']):>7} {r['goal'][:24]:>24} "
                     f"{'-' if r['met'] is None else ('yes' if r['met'] else 'NO')}")
    return '\n'.join(lines)


def _steal_text(steal: dict[str, float | None]) -> str:
    known = {k: v for k, v in steal.items() if v is not None}
    if not known:
        return ''
    return ('  Host CPU steal while each ran (/proc/stat): '
            + ', '.join(f'{k} {v:.1f} %' for k, v in known.items()) + '.')


def markdown(doc: dict, command: str) -> str:
    """BENCHMARKS.md text: machine, date, command and one table row per figure."""
    m = doc['machine']

    def fmt(v):
        return '–' if v is None else (f'{v:.3g}' if isinstance(v, float) else str(v))
    lines = ['# Benchmarks', '',
             f"Measured {doc['date']} with `{command}`{' (quick sizes)' if doc['quick'] else ''} on "
             f"{m.get('cpu', '?')}, {m.get('cpus', '?')} CPUs, Python {m.get('python')}, "
             f"load average at start {', '.join(f'{x:.2f}' for x in m.get('load_avg', ()))}.  "
             'Baselines are measured in the same run, so the ratios hold on a shared machine.'
             + _steal_text(doc.get('host_steal_percent') or {}), '',
             '| benchmark | figure | value | unit | baseline | baseline is | ratio | goal | met |',
             '|---|---|---|---|---|---|---|---|---|']
    for r in doc['rows']:
        met = '–' if r['met'] is None else ('yes' if r['met'] else '**no**')
        lines.append(f"| {r['benchmark']} | {r['figure']} | {fmt(r['value'])} | {r['unit']} | {fmt(r['baseline'])} "
                     f"| {r['baseline_label']} | {fmt(r['ratio'])} | {r['goal']} | {met} |")
    return '\n'.join(lines) + '\n'
