"""Figures, tables and ``docs/results.md`` from merged study results (numbers never typed in)."""
from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from antenna_es.studies import LEO_TLE_CONTROLLERS, TOL, BasinSpec, GainsSpec, merge


def _figure():
    from matplotlib.figure import Figure
    return Figure


def basin_outputs(out: Path, spec: BasinSpec) -> dict[str, Any]:
    m = merge('basin', out, basin=spec)
    n = spec.n
    tc = m['t_converge'].reshape(n, n)
    frac = float(np.mean(m['converged']))
    fig = _figure()(figsize=(6.4, 5.2))
    ax = fig.add_subplot()
    img = ax.imshow(np.where(np.isfinite(tc), tc, np.nan).T, origin='lower', aspect='equal', cmap='viridis',
                    extent=[-spec.span, spec.span, -spec.span, spec.span])
    ax.contourf(np.linspace(-spec.span, spec.span, n), np.linspace(-spec.span, spec.span, n),
                (~np.isfinite(tc)).T.astype(float), levels=[0.5, 1.5], colors=['#d62728'], alpha=0.85)
    ax.plot([np.pi / 4], [np.pi / 2], 'o', color='white', mec='k', label='θd')
    ax.set_xlabel('initial θ1 (rad)')
    ax.set_ylabel('initial θ2 (rad)')
    ax.set_title(f'Convergence time to |θ − θd| ≤ {TOL} rad (red: not within {spec.duration:g} s)\n'
                 f'{frac * 100:.1f} % of {n}×{n} postures converge')
    fig.colorbar(img, ax=ax, label='t_converge (s)')
    ax.legend(loc='lower right')
    png = out / 'basin' / 'basin.png'
    fig.savefig(png, dpi=110, bbox_inches='tight')
    summary = {'grid': n, 'duration_s': spec.duration, 'fraction_converged': frac,
               't_converge_median_s': float(np.nanmedian(tc)) if np.isfinite(tc).any() else None,
               't_converge_p95_s': float(np.nanpercentile(tc, 95)) if np.isfinite(tc).any() else None}
    (out / 'basin' / 'basin.json').write_text(json.dumps(summary, indent=2) + '\n')
    return {'summary': summary, 'figure': png}


def gains_outputs(out: Path, spec: GainsSpec) -> dict[str, Any]:
    rows = merge('gains', out, gains=spec)
    fig = _figure()(figsize=(10, 4.2))
    ax1, ax2 = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    for eps in spec.epsilons:
        sel = sorted((r for r in rows if r['epsilon'] == eps), key=lambda r: r['ratio'])
        ratios = [r['ratio'] for r in sel]
        ax1.plot(ratios, [r['offset'][0] for r in sel], 'o-', label=f'closed loop, ε = {eps:g}')
        ax2.plot(ratios, [np.nan if r['t_converge'] is None else r['t_converge'] for r in sel], 'o-',
                 label=f'ε = {eps:g}')
    sel = sorted((r for r in rows if r['epsilon'] == spec.epsilons[0]), key=lambda r: r['ratio'])
    ax1.plot([r['ratio'] for r in sel], [r['corrected_averaged'][0] for r in sel], 'k--', lw=2,
             label='corrected averaged system')
    ax1.plot([r['ratio'] for r in sel], [r['paper_averaged'][0] for r in sel], 'k:', lw=2,
             label='paper eq. (averaged)')
    ax1.set_xlabel('k2 / k1')
    ax1.set_ylabel('steady θ1 − θ1d (rad)')
    ax1.set_title('Steady θ1 offset (posture red, last 10 s)')
    ax1.legend(fontsize=8)
    ax2.set_xlabel('k2 / k1')
    ax2.set_ylabel(f't_converge to {TOL} rad (s)')
    ax2.set_title(f'Convergence time (none where the offset exceeds {TOL} rad)')
    ax2.legend(fontsize=8)
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
    png = out / 'gains' / 'gains.png'
    fig.savefig(png, dpi=110, bbox_inches='tight')
    (out / 'gains' / 'gains.json').write_text(json.dumps(rows, indent=2) + '\n')
    errs = [(abs(r['corrected_averaged'][0] - r['offset'][0]) / abs(r['offset'][0]), r) for r in rows
            if abs(r['offset'][0]) > 5e-3]
    worst, worst_row = max(errs, key=lambda e: e[0])
    return {'rows': rows, 'figure': png, 'worst_rel_error': worst, 'worst_at': worst_row,
            'median_rel_error': float(np.median([e for e, _ in errs]))}


def compare_outputs(out: Path) -> dict[str, Any]:
    rows = merge('compare', out)
    fig = _figure()(figsize=(10, 4))
    axes = [fig.add_subplot(1, 2, i + 1) for i in range(2)]
    for ax, scen in zip(axes, ('depoint', 'leo_pass')):
        for r in rows:
            if r['scenario'] == scen and '_series' in r:
                ax.plot(r['_series']['t'], r['_series']['loss_db'], lw=1, label=r['controller'])
        ax.set_yscale('symlog', linthresh=0.1)
        ax.set_xlabel('time (s)')
        ax.set_ylabel('pointing loss (dB)')
        ax.set_title(scen)
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    png = out / 'compare' / 'compare.png'
    fig.savefig(png, dpi=110, bbox_inches='tight')
    clean = [{k: v for k, v in r.items() if k != '_series'} for r in rows]
    (out / 'compare' / 'compare.json').write_text(json.dumps(clean, indent=2) + '\n')
    return {'rows': clean, 'figure': png, 'table': compare_table(clean)}


LEO_TLE_LABELS = {'program': 'program track alone', 'program_es': 'program track + ES', 'es': 'ES alone'}


def _below(t: np.ndarray, ours: np.ndarray, others: np.ndarray) -> tuple[float, float | None]:
    below = ours < others
    not_below = np.flatnonzero(~below)
    if not_below.size == 0:
        return 1.0, float(t[0])
    return float(np.mean(below)), (None if not_below[-1] == len(t) - 1 else float(t[not_below[-1] + 1]))


def block_rms(t: np.ndarray, loss_db: np.ndarray, block_s: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """RMS of ``loss_db`` over consecutive ``block_s`` blocks: (block start times, RMS), the last
    partial block left out."""
    n = min(len(t), max(1, int(round(block_s / (t[1] - t[0])))) if len(t) > 1 else 1)
    k = len(t) // n
    return t[:k * n:n], np.sqrt(np.mean(np.asarray(loss_db)[:k * n].reshape(k, n) ** 2, axis=1))


def below_both(rows: list[dict], block_s: float = 1.0) -> dict[str, Any]:
    """Where program + ES's loss is below both others': per sample, and per ``block_s`` block of RMS
    loss (a curve that swings through zero loss beats any other at single samples); the share of
    samples (blocks), the time from which it stays below (None: not at the end) and the blocks
    where it is not (start s, program + ES's and the best other's RMS loss, dB)."""
    series = {r['controller']: r['_series'] for r in rows}
    t = series['program_es']['t']
    loss = {c: series[c]['loss_db'] for c in ('program_es', 'program', 'es')}
    frac, since = _below(t, loss['program_es'], np.minimum(loss['program'], loss['es']))
    rms = {}
    for c, v in loss.items():
        tb, rms[c] = block_rms(t, v, block_s)
    best_other = np.minimum(rms['program'], rms['es'])
    frac_b, since_b = _below(tb, rms['program_es'], best_other)
    miss = np.flatnonzero(rms['program_es'] >= best_other)
    return {'fraction_below_both': frac, 'below_both_from_s': since, 'block_s': block_s,
            'fraction_blocks_below_both': frac_b, 'blocks_below_both_from_s': since_b,
            'blocks_not_below': [{'start_s': float(tb[i]), 'program_es_db': float(rms['program_es'][i]),
                                  'best_other_db': float(best_other[i])} for i in miss]}


def leo_tle_outputs(out: Path, study: str = 'leo_tle') -> dict[str, Any]:
    """Figure and JSON of a pass comparison (leo_tle, leo_tle_loss); the table of RMS and max loss.
    The figure: RMS loss per 1 s block of each controller (beacon losses shaded), and the elevation."""
    rows = merge(study, out)
    fig = _figure()(figsize=(9, 6))
    ax, ax_el = fig.add_subplot(2, 1, 1), fig.add_subplot(2, 1, 2, sharex=None)
    for r in rows:
        label = (f"{LEO_TLE_LABELS[r['controller']]}: RMS {r['rms_loss_db']:.3f} dB, "
                 f"max {r['max_loss_db']:.2f} dB")
        tb, rms = block_rms(r['_series']['t'], r['_series']['loss_db'])
        ax.step(tb, rms, where='post', lw=0.9, label=label)
    for k, d in enumerate(rows[0].get('dropouts') or []):
        ax.axvspan(d['start_s'], d['end_s'], color='tab:red', alpha=0.12, lw=0,
                   label='beacon lost' if k == 0 else None)
    ax.set_yscale('log')
    ax.set_ylim(1e-4, None)
    ax.set_ylabel('pointing loss, RMS per 1 s (dB)')
    ax.set_title(f"{study}: ISS pass, 1.2 m Ku dish, controller's TLE {rows[0]['along_track_s']:g} s behind")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which='both')
    first = rows[0]['_series']
    ax_el.plot(first['t'], np.degrees(first['elevation']), 'k')
    ax_el.set_xlabel('time from start_utc (s)')
    ax_el.set_ylabel('true elevation (deg)')
    ax_el.grid(alpha=0.3)
    png = out / study / f'{study}.png'
    fig.savefig(png, dpi=110, bbox_inches='tight')
    comparison = below_both(rows)
    clean = [{k: v for k, v in r.items() if k != '_series'} for r in rows]
    (out / study / f'{study}.json').write_text(json.dumps({'rows': clean, **comparison}, indent=2) + '\n')
    loss_cols = bool(clean[0].get('dropouts'))
    head = '| controller | RMS loss (dB) | max loss (dB) | within θ3dB/10 | RMS torque τ1 / τ2 (N·m) |'
    rule = '|---|---|---|---|---|'
    if loss_cols:
        head += ' beacon lost: RMS / max loss (dB) | recovered (s after) |'
        rule += '---|---|'
    lines = [head, rule]
    order = {c: i for i, c in enumerate(LEO_TLE_CONTROLLERS)}
    for r in sorted(clean, key=lambda r: order[r['controller']]):
        line = (f"| {LEO_TLE_LABELS[r['controller']]} | {r['rms_loss_db']:.4f} | {r['max_loss_db']:.3f} | "
                f"{r['fraction_within_bw_over_10'] * 100:.1f} % | {_f(r['torque_rms_Nm'])} |")
        if loss_cols:
            d = r['dropouts'][0]
            rec = 'never' if d['recovered_s'] is None else f"{d['recovered_s']:.2f}"
            line += f" {_f(d['rms_loss_db'])} / {_f(d['max_loss_db'])} | {rec} |"
        lines.append(line)
    return {'rows': clean, 'figure': png, 'table': '\n'.join(lines), **comparison}


def _f(v, fmt='{:.3g}'):
    if v is None:
        return '–'
    if isinstance(v, list):
        return ' / '.join(_f(x, fmt) for x in v)
    return fmt.format(v)


def compare_table(rows: list[dict]) -> str:
    lines = ['| scenario | controller | angles needed | convergence / re-peak (s) | steady error or loss | '
             'RMS torque τ1 / τ2 (N·m) |', '|---|---|---|---|---|---|']
    for r in rows:
        if r['scenario'] == 'paper':
            conv, steady = _f(r.get('t_converge')), f"{_f(r.get('steady_error_rad'))} rad"
        elif r['scenario'] == 'depoint':
            conv = _f(r.get('repeak_s'))
            steady = f"{_f(r.get('steady_rms_loss_db'))} dB RMS"
        else:
            conv = 'track lost at ' + _f(r.get('track_lost_at_s')) + ' s' if r.get('track_lost_at_s') else 'kept'
            steady = f"{_f(r.get('rms_loss_db'))} dB RMS, max {_f(r.get('max_loss_db'))} dB"
        lines.append(f"| {r['scenario']} | {r['controller']} | {'yes' if r['needs_angles'] else 'no'} | {conv} | "
                     f"{steady} | {_f(r['torque_rms_Nm'])} |")
    return '\n'.join(lines)


def _versus_classical(rows: list[dict]) -> str:
    """cernml_es against classical_es on depoint (re-peak times) and leo_pass (the track), from the rows."""
    by = {(r['controller'], r['scenario']): r for r in rows}
    lib, cls = by.get(('cernml_es', 'depoint')), by.get(('classical_es', 'depoint'))
    if lib is None or cls is None or None in lib['repeak_s'] + cls['repeak_s']:
        return ''
    track = {c: by[(c, 'leo_pass')].get('track_lost_at_s') for c in ('cernml_es', 'classical_es')}
    kept = lambda c: 'keeps the track' if track[c] is None else f"loses it at {track[c]:.0f} s"   # noqa: E731
    return (f"On depoint the library's ES re-peaks in {min(lib['repeak_s']):.1f}–{max(lib['repeak_s']):.1f} s "
            f"(classical_es: {min(cls['repeak_s']):.1f}–{max(cls['repeak_s']):.1f} s); on leo_pass it "
            f"{kept('cernml_es')} (classical_es {kept('classical_es')}).")


def compare_section(compare: dict, rel) -> str:
    """The report's ``compare`` section: table, figure, and what the rows say."""
    return f"""## Controllers compared (`compare`)

{compare['table']}

![compare]({rel(compare['figure'])})

The symmetric-product ES law (`es`) needs the received power only.  The
baselines (classical perturbation ES with a PD loop on the encoders, the
step-track of antenna control units, and `cernml_es`, Scheinker's bounded
ES from the `cernml-extremum-seeking` library on the same PD loop) need
angle measurements.  `classical_es` and `step_track` run at gains scaled
from one tuning on the paper scenario (15 % θ3dB steps for step-track);
`cernml_es` at the pick of a 3 × 3 gain/amplitude grid per scenario
([cernml_es.md](cernml_es.md), which also gives `classical_es` the same
grid); the ES law uses each scenario's own tuning (see the scenario
files), so this is a comparison of methods as shipped, not of best-tuned
controllers.  {_versus_classical(compare['rows'])}  `classical_es` stays only as what the library does
not implement: the gradient-estimate form of perturbation ES (high-pass,
demodulate, integrate; Krstić & Wang, the antenna-pointing comparison of
Shore et al.), whose rate grows with the gradient and needs a slew limit,
where the bounded ES puts the cost into the dither's phase and is bounded
by construction; and a baseline stepped for a whole batch at once (the
library steps one trajectory at a time).  The ES law's RMS torque is mostly its dither
(amplitude k h/ε at the dither frequency 1/(2πε)): it pays for measuring
no angle with actuator work, which `max_torque` and the torque-rate limit of
the controller bound on real hardware.
"""


def write_results_md(out: Path, doc: Path, basin: dict, gains: dict, compare: dict,
                     commands: list[str]) -> Path:
    import shutil
    rel = lambda p: os.path.relpath(p, doc.parent)          # noqa: E731
    figdir = doc.parent / 'results'
    figdir.mkdir(parents=True, exist_ok=True)
    for res in (basin, gains, compare):                     # the report's figures live beside it
        res['figure'] = Path(shutil.copy2(res['figure'], figdir / Path(res['figure']).name))
    b = basin['summary']
    if b['fraction_converged'] >= 1.0:
        basin_sentence = ('Every posture of the grid converges.  This backs the paper\'s remark that the domain '
                          'of attraction "may not necessarily be small": the proof gives local practical '
                          'stability only, but with the quadratic (radially unbounded) cost of Section 4 the '
                          'whole grid is attracted.')
    else:
        basin_sentence = ('The red region is where a posture does not converge within T.  The paper proves '
                          'local practical stability only and remarks that the domain of attraction "may not '
                          'necessarily be small"; this map shows how large it is.')
    text = f"""# Results: beyond the paper

Generated by `antenna-es study all`; every number below is read from the study
files under `{rel(out)}/` (never typed in).  Regenerate with:

```bash
{chr(10).join(commands)}
```

## Domain of attraction (`basin`)

![basin]({rel(basin['figure'])})

A {b['grid']}×{b['grid']} grid of initial postures over θ1, θ2 ∈ [−π, π] for the
paper scenario (ε = 0.01, k1 = 0.2, k2 = 0.1, {b['duration_s']:g} s).
**{b['fraction_converged'] * 100:.1f} %** of the postures reach and keep
|θ − θd| ≤ {TOL} rad within {b['duration_s']:g} s (median convergence time
{_f(b['t_converge_median_s'])} s, 95th percentile {_f(b['t_converge_p95_s'])} s).
{basin_sentence}

## Gains: where the averaged model holds (`gains`)

![gains]({rel(gains['figure'])})

Steady θ1 offset (mean over the last 10 s, posture red) against k2/k1 for
several ε, next to the steady offset both averaged systems predict.  Where the
offset exceeds the {TOL} rad band the loop never "converges" in the paper's
sense, so the right panel has no point there.  The
offset does not shrink with ε and grows like (k2/k1)².  The paper's eq.
(averaged) predicts none; the corrected averaged system of
[averaging.md](averaging.md) predicts it with a median error of
{gains['median_rel_error'] * 100:.1f} % over the points with an offset above 5 mrad; the
worst, {gains['worst_rel_error'] * 100:.0f} %, is at ε = {gains['worst_at']['epsilon']:g},
k2/k1 = {gains['worst_at']['ratio']:g}, where the convergence time is
{_f(gains['worst_at']['t_converge'])} s: the azimuth stiffness ∝ k2² is so small that θ2
is still settling in the last 10 s of the 100 s run.

{compare_section(compare, rel)}"""
    doc.parent.mkdir(parents=True, exist_ok=True)
    doc.write_text(text)
    return doc


# --------------------------------------------------------------------------
# latency: convergence over (ε, latency) and (ε, reporting rate) with the predicted boundary
# --------------------------------------------------------------------------
_LATENCY_COLUMNS = ('kind', 'epsilon', 'latency_s', 'receiver_rate_hz', 'near_converged', 'settled_near',
                    'named_converged', 'named', 'offset_near_1', 'offset_near_2', 'pred_stable',
                    'pred_decay_rate', 'pred_offset_1', 'pred_offset_2', 'pred_delay_s', 'pred_delay_over_epsilon',
                    'pred_samples_per_period', 'pred_gain', 'pred_latency_limit_s')


def _latency_row(c: dict) -> dict:
    p = c['predicted']
    off = c['offset_near'] or [None, None]
    return {'kind': c['kind'], 'epsilon': c['epsilon'], 'latency_s': c['latency_s'],
            'receiver_rate_hz': c['receiver_rate_hz'], 'near_converged': c['near_converged'],
            'settled_near': c['settled_near'],
            'named_converged': c['named_converged'], 'named': c['named'],
            'offset_near_1': off[0], 'offset_near_2': off[1], 'pred_stable': p['stable'],
            'pred_decay_rate': p['decay_rate'], 'pred_offset_1': p['steady_offset'][0],
            'pred_offset_2': p['steady_offset'][1], 'pred_delay_s': p['delay_s'],
            'pred_delay_over_epsilon': p['delay_over_epsilon'], 'pred_samples_per_period': p['samples_per_period'],
            'pred_gain': p['gain'], 'pred_latency_limit_s': p['latency_limit_s']}


def _first_loss(values: list[float], ok: list[bool]) -> tuple[float | None, float | None]:
    """(last value that converges, first that does not), scanning ``values`` in order from the first."""
    last = None
    for v, good in zip(values, ok):
        if not good:
            return last, v
        last = v
    return last, None


def latency_summary(rows: list[dict], spec) -> dict[str, Any]:
    """Agreement of the predicted stability with the closed loop, per map, per ε, and the offsets."""
    out: dict[str, Any] = {}
    for kind in ('delay', 'rate'):
        sel = [r for r in rows if r['kind'] == kind]
        agree = [r['pred_stable'] == r['near_converged'] for r in sel]
        out[kind] = {'cells': len(sel), 'agree': int(sum(agree)),
                     'disagree_at': [[r['epsilon'], r['latency_s'] if kind == 'delay' else r['receiver_rate_hz']]
                                     for r, a in zip(sel, agree) if not a],
                     'named_all_converge': int(sum(r['named_converged'] == r['named'] for r in sel)),
                     'near_converge': int(sum(r['near_converged'] for r in sel))}
    per_eps = []
    for eps in spec.epsilons:
        d = sorted((r for r in rows if r['kind'] == 'delay' and r['epsilon'] == eps), key=lambda r: r['latency_s'])
        q = sorted((r for r in rows if r['kind'] == 'rate' and r['epsilon'] == eps),
                   key=lambda r: -r['receiver_rate_hz'])
        last, first = _first_loss([r['latency_s'] for r in d], [r['near_converged'] for r in d])
        p_last, p_first = _first_loss([r['latency_s'] for r in d], [r['pred_stable'] for r in d])
        lost = False
        regained = []
        for r in d:                                # latencies that converge again after a loss
            lost = lost or not r['near_converged']
            if lost and r['near_converged']:
                regained.append(r['latency_s'])
        r_last, r_first = _first_loss([r['receiver_rate_hz'] for r in q], [r['near_converged'] for r in q])
        pr_last, pr_first = _first_loss([r['receiver_rate_hz'] for r in q], [r['pred_stable'] for r in q])
        limit = d[0]['pred_latency_limit_s'] if d and d[0]['pred_stable'] else None
        mid = None if last is None or first is None else 0.5 * (last + first)
        per_eps.append({'epsilon': eps, 'closed_loop_latency_bracket_s': [last, first],
                        'predicted_latency_limit_s': limit,
                        'limit_rel_error': None if mid is None or limit is None else (limit - mid) / mid,
                        'predicted_bracket_s': [p_last, p_first], 'regained_at_s': regained,
                        'closed_loop_rate_bracket_hz': [r_last, r_first], 'predicted_rate_bracket_hz':
                        [pr_last, pr_first],
                        'samples_per_period_at_rate_bracket': [None if v is None else v * 2 * np.pi * eps
                                                               for v in (r_last, r_first)]})
    out['per_epsilon'] = per_eps
    errs = []
    for r in rows:
        if r['settled_near'] and r['pred_stable']:            # converged, and done moving within the run
            meas = np.array([r['offset_near_1'], r['offset_near_2']])
            pred = np.array([r['pred_offset_1'], r['pred_offset_2']])
            errs.append(float(np.linalg.norm(pred - meas) / np.linalg.norm(meas)))
    out['offset'] = {'cells': len(errs), 'median_rel_error': float(np.median(errs)) if errs else None,
                     'max_rel_error': float(np.max(errs)) if errs else None,
                     'within_10_percent': int(sum(e <= 0.1 for e in errs))}
    return out


def _latency_panel(ax, theory_x, theory_y, decay, rows, xkey, ykey, yscale, boundary=None):
    """Predicted decay rate (colour), the predicted boundary (its zero contour, or the curve
    ``boundary`` = (x, y)), closed-loop cells."""
    lim = 0.15                                       # 1/s: both panels on one colour scale
    x, y = np.asarray(theory_x), np.asarray(theory_y) * yscale
    img = ax.pcolormesh(x, y, np.clip(decay, -lim, lim).T, cmap='RdBu', vmin=-lim, vmax=lim, shading='nearest',
                        alpha=0.55)
    if boundary is None:
        ax.contour(x, y, decay.T, levels=[0.0], colors='k', linewidths=1.6)
    else:
        ax.plot(boundary[0], np.asarray(boundary[1]) * yscale, 'k-', lw=1.6)
    styles = {'all': dict(marker='o', color='tab:green', mfc='tab:green', ls=''),
              'near': dict(marker='o', color='tab:green', mfc='none', ls=''),
              'none': dict(marker='x', color='tab:red', ls='')}
    labels = {'all': 'closed loop: near and named postures converge', 'near': 'near postures only',
              'none': 'near postures do not converge'}
    handles = []
    for key in ('all', 'near', 'none'):
        pts = [(r['epsilon'], r[ykey] * yscale) for r in rows
               if (key == 'all' and r['near_converged'] and r['named_converged'] == r['named'])
               or (key == 'near' and r['near_converged'] and r['named_converged'] < r['named'])
               or (key == 'none' and not r['near_converged'])]
        if pts:
            ax.plot(*zip(*pts), ms=5, **styles[key])
        handles.append(ax.plot([], [], ms=5, label=labels[key], **styles[key])[0])
    handles.append(ax.plot([], [], 'k-', lw=1.6, label='predicted boundary (decay rate 0)')[0])
    from matplotlib.ticker import NullFormatter, ScalarFormatter
    ax.set_xscale('log')
    ax.set_xticks(sorted({r['epsilon'] for r in rows}))
    ax.xaxis.set_major_formatter(ScalarFormatter())
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel('ε (s)')
    return img, handles


def latency_outputs(out: Path, spec) -> dict[str, Any]:
    import csv
    m = merge('latency', out, latency=spec)
    rows = [_latency_row(c) for c in m['cells']]
    summary = latency_summary(rows, spec)
    from matplotlib.ticker import NullFormatter, ScalarFormatter
    fig = _figure()(figsize=(13, 6.2))
    ax1, ax2 = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    td, tr = m['theory_delay'], m['theory_rate']
    img, handles = _latency_panel(ax1, td['epsilon'], td['latency_s'], np.array(td['decay_rate']),
                         [r for r in rows if r['kind'] == 'delay'], 'epsilon', 'latency_s', 1e3)
    eps_line = np.array(td['epsilon'])
    handles += ax1.plot(eps_line, 2 * np.pi * eps_line * 1e3, 'k:', lw=1, label='(a) one dither period, 2πε')
    ax1.set_ylim(0, max(td['latency_s']) * 1e3)
    ax1.set_ylabel('receiver latency (ms)')
    ax1.set_title('(a) ε and receiver latency\n(500 Hz law, a report every sample)', fontsize=10)
    _latency_panel(ax2, tr['epsilon'], tr['receiver_rate_hz'], np.array(tr['decay_rate']),
                   [r for r in rows if r['kind'] == 'rate'], 'epsilon', 'receiver_rate_hz', 1.0,
                   boundary=(tr['epsilon'], tr['fewest_rate_hz']))
    eps_line = np.array(tr['epsilon'])
    handles += ax2.plot(eps_line, 2 / (2 * np.pi * eps_line), 'k--', lw=1, label='(b) 2 reports per dither period')
    ax2.set_yscale('log')
    ax2.set_yticks(sorted({r['receiver_rate_hz'] for r in rows if r['kind'] == 'rate'}))
    ax2.yaxis.set_major_formatter(ScalarFormatter())
    ax2.yaxis.set_minor_formatter(NullFormatter())
    ax2.set_ylim(min(tr['receiver_rate_hz']), max(tr['receiver_rate_hz']))
    ax2.set_ylabel('receiver reports per second (held between)')
    ax2.set_title('(b) ε and reporting rate\n(no latency)', fontsize=10)
    ax2.text(0.03, 0.04, '≤ 2 reports per dither period:\nthe reports alias the dither, no prediction',
             transform=ax2.transAxes, fontsize=8, va='bottom')
    fig.legend(handles=handles, fontsize=8, loc='lower center', ncol=3, bbox_to_anchor=(0.45, -0.08))
    fig.colorbar(img, ax=[ax1, ax2], label='predicted decay rate (1/s; < 0: grows)', shrink=0.85)
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
    d = out / 'latency'
    png = d / 'latency.png'
    fig.savefig(png, dpi=110, bbox_inches='tight')
    with open(d / 'latency.csv', 'w', newline='') as fh:
        writer = csv.DictWriter(fh, fieldnames=_LATENCY_COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    (d / 'latency.json').write_text(json.dumps({'summary': summary, 'cells': rows}, indent=2) + '\n')
    return {'summary': summary, 'rows': rows, 'figure': png, 'csv': d / 'latency.csv', 'json': d / 'latency.json'}
