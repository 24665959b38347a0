"""Benchmarks behind ``antenna-es bench``, apart from the product: each returns rows measured in one run.

A row: ``{'benchmark', 'figure', 'value', 'unit', 'baseline', 'baseline_label',
'ratio', 'goal', 'met'}``.  Baselines are measured in the same run, so the
ratios hold on a noisy shared machine.  A benchmark registers with
:func:`benchmark` in a module of this package listed in :data:`PLUGINS`; an
opt-in one (:data:`OPT_IN`: it loads the machine for minutes) runs only when
named with ``--only``.
The product never imports this package; its one hook into the nodes is the
step trace of :mod:`antenna_es.nodes._trace` (an environment variable).
"""
from __future__ import annotations

import importlib
import os
import platform
import sys
import time
from typing import Any, Callable

from antenna_es.bench._proc import cpu_times, steal_percent
from antenna_es.errors import AntennaEsError

Row = dict[str, Any]
#: The modules that register benchmarks, in the order ``antenna-es bench`` runs them.
PLUGINS = ('batch', 'bag', 'analysis', 'lockstep', 'realtime', 'memory', 'startup', 'rtload', 'dask_study',
           'program_track')
REGISTRY: dict[str, Callable[[bool], list[Row]]] = {}
#: registered benchmarks that run only when named (``antenna-es bench --only NAME``)
OPT_IN: set[str] = set()


class BenchError(AntennaEsError, RuntimeError):
    """A benchmark could not measure what it reports (``antenna-es bench`` prints one error line)."""


def benchmark(name: str, opt_in: bool = False):
    """Register ``fn(quick: bool) -> list[Row]`` under ``name`` (``opt_in``: only when named)."""
    def wrap(fn):
        REGISTRY[name] = fn
        if opt_in:
            OPT_IN.add(name)
        return fn
    return wrap


def default_names() -> list[str]:
    """The benchmarks a run without names runs: every registered one but the opt-in ones."""
    return [name for name in REGISTRY if name not in OPT_IN]


def row(benchmark: str, figure: str, value: float, unit: str, baseline: float | None, baseline_label: str,
        goal: str, met: bool | None) -> Row:
    ratio = None if not baseline else value / baseline
    return {'benchmark': benchmark, 'figure': figure, 'value': float(value), 'unit': unit,
            'baseline': None if baseline is None else float(baseline), 'baseline_label': baseline_label,
            'ratio': ratio, 'goal': goal, 'met': met}


def machine() -> dict[str, Any]:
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


def run(names: list[str] | None, quick: bool, progress: Callable[[str], None] = lambda s: None) -> dict:
    """Run the named benchmarks (all but the opt-in ones when None); return the JSON document.

    ``host_steal_percent``: for each benchmark, the CPU time the hypervisor
    took while it ran (/proc/stat); on a shared VM a slow row next to a high
    figure here is the host, not the code.
    """
    load_plugins()
    chosen = default_names() if not names else names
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


def load_plugins() -> dict[str, Callable[[bool], list[Row]]]:
    """Import the modules of :data:`PLUGINS` (each registers its benchmarks); the registry, in the
    order of :data:`PLUGINS` whichever module was imported first."""
    for name in PLUGINS:
        importlib.import_module(f'{__name__}.{name}')
    rank = {f'{__name__}.{name}': i for i, name in enumerate(PLUGINS)}
    ordered = sorted(REGISTRY.items(), key=lambda item: rank.get(item[1].__module__, len(rank)))
    REGISTRY.clear()
    REGISTRY.update(ordered)
    return REGISTRY


def summary(name: str) -> str:
    """The first line of benchmark ``name``'s docstring (``antenna-es bench --help``), with a note on
    an opt-in one."""
    doc = (REGISTRY[name].__doc__ or '').strip()
    first = doc.splitlines()[0] if doc else ''
    return first + (f' (opt-in: --only {name})' if name in OPT_IN else '')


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
