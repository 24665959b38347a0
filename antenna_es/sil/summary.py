"""The summary of a SIL run: metrics and message counts from its bag, and the text ``antenna-es run`` prints."""
from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from antenna_es.errors import AntennaEsError

if TYPE_CHECKING:
    from antenna_es.sil.run import RunResult


def bag_summary(out: Path) -> tuple[dict[str, Any] | None, dict[str, int]]:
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
    wall = f'{res.wall_time:.3g} s' if math.isfinite(res.wall_time) else 'n/a'
    lines.append(f'simulated {res.sim_time:g} s in {wall} wall from the first sample to the last: '
                 f'real-time factor {rtf}')
    m = res.metrics
    if m and m.get('final_error_norm_rad') is not None:       # None: the bag has no source direction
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
    if res.phases:
        lines.append(format_phases(res.phases))
    lines.append(f'logs: {res.log_dir}')
    return '\n'.join(lines)


def format_phases(phases: dict[str, float]) -> str:
    """One line: each phase's wall seconds, the nodes' exits within ``stop``, and the total."""
    from antenna_es.sil.run import PHASES
    parts = []
    for phase in PHASES:
        if phase not in phases:
            continue
        text = f'{phase} {phases[phase]:.2f}'
        if phase == 'simulate' and 'stepping' in phases:
            text += f' (stepping {phases["stepping"]:.2f})'
        stops = {k[5:]: v for k, v in phases.items() if k.startswith('stop ')}
        if phase == 'stop' and stops:
            text += ' (' + ', '.join(f'{n} {v:.2f}' for n, v in sorted(stops.items(), key=lambda kv: kv[1])) + ')'
        parts.append(text)
    total = sum(phases.get(p, 0.0) for p in PHASES)
    return f'timing, s: {", ".join(parts)}; total {total:.2f}'

