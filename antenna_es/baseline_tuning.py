"""cernml_es's tuning: a 3 × 3 grid over the library's gain and dither amplitude per scenario.

The budget is the classical baseline's: a handful of gain/amplitude values tried on the paper
scenario and on one dB pattern, nothing else tuned (same PD inner loop, step period, sampling
and the library's default adaptive-amplitude sigmoid).  Each point is one ``compare`` item
(:func:`antenna_es.studies.compare_item`); the pick is the point with the best score of its
scenario: paper, the convergence time (ties: the steady error); depoint and leo_pass, the RMS
pointing loss over the whole run.  The picks are core.baselines.CERNML_TUNED.

    python -m antenna_es.baseline_tuning [SCENARIO ...] > tuning.md
    python -m antenna_es.baseline_tuning --classical depoint leo_pass   # the same budget, classical_es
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


def classical_rows(scenario: str) -> list[dict[str, Any]]:
    """The same 3 × 3 budget for classical_es, as a check of fairness: its shipped gain and dither
    amplitude (core.baselines.make_baseline) times 1/3, 1, 3 and 1/2, 1, 2."""
    from antenna_es.studies import _compare_scenario, compare_item, make_controller
    shipped = make_controller('classical_es', _compare_scenario(scenario)).params
    rows = []
    for g in (1 / 3, 1.0, 3.0):
        for a in (0.5, 1.0, 2.0):
            row = compare_item('classical_es', scenario, {'gain': shipped.gain * g, 'amplitude': shipped.amplitude * a})
            row.pop('_series', None)
            rows.append({**row, 'gain': g, 'amplitude': a})
    return rows


def best(rows: list[dict[str, Any]]) -> dict[str, Any]:
    return min(rows, key=score)


def main(argv: list[str] | None = None) -> int:
    """``[--classical] [SCENARIO ...]``: the grid's table (--classical: classical_es's, as factors)."""
    args = list(argv if argv is not None else sys.argv[1:])
    classical = '--classical' in args
    scenarios = [a for a in args if a != '--classical'] or list(SCENARIOS)
    print('| scenario | gain | amplitude | score | picked |\n|---|---|---|---|---|')
    for scenario in scenarios:
        rows = classical_rows(scenario) if classical else grid_rows(scenario)
        pick = best(rows)
        for r in rows:
            s = score(r)
            print(f"| {scenario} | {r['gain']:g} | {r['amplitude']:g} | {s[0]:.4g} / {s[1]:.4g} | "
                  f"{'**yes**' if r is pick else ''} |", flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
