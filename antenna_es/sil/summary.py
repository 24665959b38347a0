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


def scheduling_refused(statuses: dict[str, dict[str, str]], seen: set[str]) -> list[str]:
    """A warning line for each node in ``statuses`` (name -> its /diagnostics values) whose
    ``scheduling`` says its rt_priority was refused, once each (``seen``: the nodes already named)."""
    lines = []
    for node, values in statuses.items():
        text = values.get('scheduling', '')
        if 'refused' in text and node not in seen:
            seen.add(node)
            lines.append(f'warning: {node} runs with {text}: busy processes can delay its loop (grant '
                         f'CAP_SYS_NICE or an rtprio limit, docs/gimbal.md)')
    return lines


def realtime_lines(scheduling: dict[str, str], plant: dict[str, str], controller: dict[str, str]) -> list[str]:
    """The scheduling and late-tick lines of a realtime run: each node's scheduling in words, and the
    counts of the plant's final and the controller's 'stopped' /diagnostics values (left out where
    a node did not report them)."""
    late = []
    if 'ticks_late' in controller:
        late.append(f'es_controller {controller["ticks_late"]} of {controller.get("commands_published", "?")} ticks '
                    f'late (> {_ms(controller.get("late_threshold_s"))} ms), {controller.get("overruns", "?")} '
                    f'slots missed')
    if 'periods_late' in plant:
        late.append(f'plant_simulator {plant["periods_late"]} of {plant.get("samples", "?")} periods late '
                    f'(> {_ms(plant.get("late_threshold_s"))} ms), {plant.get("periods_skipped", "?")} skipped '
                    f'({plant.get("schedule_resets", "?")} schedule resets)')
    return (([f'scheduling: {", ".join(f"{n} {v}" for n, v in scheduling.items())}'] if scheduling else [])
            + ([f'late: {"; ".join(late)}'] if late else []))


def _ms(seconds: str | None) -> str:
    try:
        return f'{float(seconds) * 1e3:.3g}'
    except (TypeError, ValueError):
        return '?'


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
    if res.plant_final.get('mode') == 'realtime':
        lines += realtime_lines(res.scheduling, res.plant_final, res.controller_final)
        lines += scheduling_refused({n: {'scheduling': v} for n, v in res.scheduling.items()}, set())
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

