"""cernml_es's tuning: a 3 × 3 grid over the library's gain and dither amplitude per scenario.

The budget is the classical baseline's: a handful of gain/amplitude values tried on the paper
scenario and on one dB pattern, nothing else tuned (same PD inner loop, step period, sampling
and the library's default adaptive-amplitude sigmoid).  Each point is one ``compare`` item
(:func:`antenna_es.studies.compare_item`); the pick is the point with the best score of its
scenario: paper, the convergence time (ties: the steady error); depoint and leo_pass, the RMS
pointing loss over the whole run.  The picks are core.baselines.CERNML_TUNED.

    python -m antenna_es.baseline_tuning [SCENARIO ...] > tuning.md
"""
from __future__ import annotations

import sys
from typing import Any

#: gains (paper: 1/paper unit; dB patterns: 1/dB) and amplitudes (paper: rad; dB: θ3dB)
GRID = {'paper': ((10.0, 30.0, 100.0), (0.05, 0.1, 0.2)),
        'db': ((1.0, 3.0, 10.0), (0.05, 0.1, 0.2))}
SCENARIOS = ('paper', 'depoint', 'leo_pass')


def score(row: dict[str, Any]) -> tuple[float, float]:
    """Lower is better: (convergence time, steady error) for paper, (RMS loss, max loss) otherwise."""
    if row['scenario'] == 'paper':
        tc = row.get('t_converge')
        return (float('inf') if tc is None else tc, row['steady_error_rad'])
    return (row['rms_loss_db'], row['max_loss_db'])


def grid_rows(scenario: str) -> list[dict[str, Any]]:
    """Every grid point of ``scenario`` as a compare row, with its gain and amplitude (grid units)."""
    from antenna_es.studies import _compare_scenario, compare_item
    scn = _compare_scenario(scenario)
    db = scn.power.model != 'paper'
    gains, amplitudes = GRID['db' if db else 'paper']
    rows = []
    for gain in gains:
        for amplitude in amplitudes:
            fields = {'gain': gain, 'amplitude': amplitude * (scn.power.beamwidth if db else 1.0)}
            row = compare_item('cernml_es', scenario, fields)
            row.pop('_series', None)
            rows.append({**row, 'gain': gain, 'amplitude': amplitude})
    return rows


def best(rows: list[dict[str, Any]]) -> dict[str, Any]:
    return min(rows, key=score)


def main(argv: list[str] | None = None) -> int:
    scenarios = (argv if argv is not None else sys.argv[1:]) or list(SCENARIOS)
    print('| scenario | gain | amplitude | score | picked |\n|---|---|---|---|---|')
    for scenario in scenarios:
        rows = grid_rows(scenario)
        pick = best(rows)
        for r in rows:
            s = score(r)
            print(f"| {scenario} | {r['gain']:g} | {r['amplitude']:g} | {s[0]:.4g} / {s[1]:.4g} | "
                  f"{'**yes**' if r is pick else ''} |", flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
