"""The paper's Section 4 simulation, headless: metrics.json and the paper's figures.

Three postures (blue, red, yellow) in one batch of the headless reference
loop (``core.loop.simulate``) at the paper's parameters, 100 s, 500 Hz
controller (torque held), 1 kHz RK4 plant; plus the steady offsets both
averaged systems predict and their trajectories for the overlay figure.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any, Callable

import numpy as np

from antenna_es.core import averaged as av
from antenna_es.core.loop import simulate
from antenna_es.core.plant import initial_state
from antenna_es.core.power import cost
from antenna_es.core.scenario import Scenario, load_scenario

POSTURES = ('blue', 'red', 'yellow')
TOLERANCE = 0.05        # rad: |θ − θd| band of t_converge (issue 2)
WINDOW = 10.0           # s: final_error is the mean over the last WINDOW s


def _progress_printer(label: str) -> Callable[[float], None]:
    last = [-1]

    def report(fraction: float) -> None:
        pct = int(fraction * 100)
        if pct // 10 != last[0] // 10:
            last[0] = pct
            print(f'  {label}: {pct:3d} %', file=sys.stderr, flush=True)
    return report


def reproduce(out: Path, scenario: Scenario | None = None, duration: float | None = None,
              figures: bool = True, quiet: bool = False) -> dict[str, Any]:
    """Run the paper scenario, write ``out/metrics.json`` (+ PNGs); return the metrics."""
    from antenna_es.analysis.metrics import convergence_time, final_error
    scn = scenario or load_scenario('paper')
    duration = scn.duration if duration is None else duration
    out.mkdir(parents=True, exist_ok=True)
    theta0 = np.stack([scn.posture(name) for name in POSTURES])
    res = simulate(scn, theta0, duration=duration, record_every=1,
                   progress=None if quiet else _progress_printer(f'closed loop, {duration:g} s'))
    err = res.error()
    src = scn.source.direction_at(0.0)
    theta_d = scn.source.angles_at(0.0)

    def h(theta):
        return cost(scn.power, theta, src, scn.es.p0)

    offsets = {label: av.steady_offset(scn.plant, scn.es, h, theta_d, corrected).tolist()
               for label, corrected in (('paper_averaged', False), ('corrected_averaged', True))}
    metrics: dict[str, Any] = {
        'scenario': scn.name, 'duration_s': duration, 'rate_hz': scn.rate_hz,
        'physics_rate_hz': scn.physics_rate_hz, 'tolerance_rad': TOLERANCE, 'window_s': WINDOW,
        'theta_d': theta_d.tolist(),
        'predicted_steady_offset': offsets,
        'postures': {},
    }
    for b, name in enumerate(POSTURES):
        e = err[:, b, :]
        tc = convergence_time(res.t, np.linalg.norm(e, axis=-1), tol=TOLERANCE)
        metrics['postures'][name] = {
            'initial_theta': theta0[b].tolist(),
            'final_error': np.asarray(final_error(res.t, e, window=WINDOW)).tolist(),
            't_converge': tc,
        }
    (out / 'metrics.json').write_text(json.dumps(metrics, indent=2, allow_nan=False) + '\n')
    if figures:
        metrics['figures'] = [str(p) for p in _figures(out, scn, res, err, h, theta0, duration)]
    return metrics


def _figures(out: Path, scn: Scenario, res, err, h, theta0, duration) -> list[Path]:
    from antenna_es.analysis import figures as fig
    theta_d = scn.source.angles_at(0.0)
    paths = [
        fig.sphere_paths({n: res.theta[:, b] for b, n in enumerate(POSTURES)}, theta_d,
                         out / 'fig2_paths_on_sphere.png', title='Paths of the attitude on S² (paper Fig. 2)'),
        fig.error_trajectories({n: (res.t, err[:, b]) for b, n in enumerate(POSTURES)},
                               out / 'fig3_error_trajectories.png',
                               title='Error trajectories θ − θd (paper Fig. 3)'),
    ]
    b = POSTURES.index('red')
    x0 = av.averaged_initial_state(scn.plant, scn.es, h, initial_state(scn.plant, theta0[b]))
    averaged = {}
    for label, corrected in (('paper eq. (averaged)', False), ('corrected averaged', True)):
        a = av.simulate_averaged(scn.plant, scn.es, h, x0, duration, corrected, n_out=2001)
        averaged[label] = (a.t, a.theta - theta_d)
    paths.append(fig.averaged_overlay(res.t, err[:, b], averaged, out / 'averaged_vs_closed_loop.png',
                                      title='Posture red: closed loop vs averaged systems'))
    paths.append(fig.power_and_torque(
        {n: {'t': res.t, 'power': res.power[:, i], 'tau': res.tau[:, i]} for i, n in enumerate(POSTURES)},
        out / 'power_and_torque.png', unit=scn.power.unit))
    return paths


def format_summary(metrics: dict[str, Any]) -> str:
    """A short plain-text table of ``metrics``."""
    lines = [f"{'posture':8} {'θ1 final err':>13} {'θ2 final err':>13} {'t_converge':>11}"]
    for name, m in metrics['postures'].items():
        tc = '-' if m['t_converge'] is None else f"{m['t_converge']:.2f} s"
        lines.append(f"{name:8} {m['final_error'][0]:13.5f} {m['final_error'][1]:13.5f} {tc:>11}")
    off = metrics['predicted_steady_offset']
    lines.append(f"predicted steady θ1 offset: paper eq. (averaged) {off['paper_averaged'][0]:+.5f} rad, "
                 f"corrected {off['corrected_averaged'][0]:+.5f} rad")
    return '\n'.join(lines)
