"""``antenna-es simulate``: the headless closed loop for any scenario, batch of postures."""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from antenna_es.commands._common import add_scheduler_argument, finite_float, positive_float, positive_int
from antenna_es.errors import ConfigError

EXAMPLES = """examples:
  antenna-es simulate                                   # scenario paper, posture red, summary
  antenna-es simulate --posture blue --posture yellow --out out/two.json
  antenna-es simulate --grid 50 --duration 60 --out out/grid.npz     # 2500 postures, 5 parts on Dask
  antenna-es simulate --grid 50 --duration 60 --scheduler serial     # the same parts in this process
  antenna-es simulate --theta0 0.1 0.2 --set controller.epsilon=0.005 --set controller.rate_hz=1000 \\
                      --set plant.physics_rate_hz=2000
  antenna-es simulate --scenario my_scenario.yaml --set plant.model=rigid
"""


def register(sub) -> None:
    p = sub.add_parser('simulate', help='headless closed loop for a scenario and a batch of postures',
                       description='Run the headless reference loop (the same core functions the nodes '
                       'use) for a scenario and a batch of initial postures; print a summary and write '
                       'JSON (metrics per posture) or NPZ (trajectories + metrics).',
                       epilog=EXAMPLES, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--scenario', default='paper', help='scenario name (config/scenarios) or YAML path')
    p.add_argument('--posture', action='append', default=[], metavar='NAME',
                   help="a named posture of the scenario (repeatable; 'all' for every one)")
    p.add_argument('--theta0', nargs=2, type=finite_float, action='append', default=[], metavar=('T1', 'T2'),
                   help='an initial posture in rad (repeatable)')
    p.add_argument('--grid', type=positive_int, metavar='N',
                   help='an N x N grid of postures over θ1, θ2 ∈ [−π, π]')
    p.add_argument('--duration', type=positive_float, metavar='S', help='simulated time, s')
    p.add_argument('--set', action='append', default=[], metavar='SECTION.KEY=VALUE',
                   help='override a scenario value, e.g. controller.epsilon=0.005 (repeatable)')
    p.add_argument('--record-every', type=positive_int, default=5, metavar='K',
                   help='keep every K-th control sample in the NPZ (default 5)')
    p.add_argument('--tol', type=positive_float, default=0.05, help='convergence band |θ − θd|, rad')
    p.add_argument('--out', type=Path, metavar='FILE', help='write FILE.json or FILE.npz')
    add_scheduler_argument(p, '--grid postures (in parts of at most 500)', default=None)
    p.set_defaults(func=command)


def _tracking(scn, res, names) -> list[dict]:
    """Pointing loss against the true source for dB patterns; re-peak per step for step depoints."""
    from antenna_es.analysis.tracking import pointing_loss_series, repeak_report, tracking_summary
    dirs = np.stack([scn.source.direction_at(t) for t in res.t])
    bw = scn.power.beamwidth
    out = []
    for b, name in enumerate(names[:10]):
        if not np.isfinite(res.theta[:, b]).all():
            continue                        # diverged: said above
        alpha, loss = pointing_loss_series(res.theta[:, b], dirs, bw)
        s = tracking_summary(res.t, alpha, loss, bw)
        print(f"{name}: θ3dB {np.rad2deg(bw):.3f}°; within θ3dB/10 {s['fraction_within_bw_over_10'] * 100:.1f} % "
              f"and θ3dB/2 {s['fraction_within_bw_over_2'] * 100:.1f} % of the time; RMS loss "
              f"{s['rms_loss_db']:.3f} dB, max {s['max_loss_db']:.2f} dB"
              + (f"; beyond θ3dB/2 first at {s['track_lost_at_s']:.1f} s" if s['track_lost_at_s'] is not None else ''))
        if scn.source.motion == 'step':
            s['steps'] = repeak_report(res.t, loss, [st[0] for st in scn.source.steps])
            for r in s['steps']:
                rp = 'never' if r['repeak_s'] is None else f"{r['repeak_s']:.2f} s"
                print(f"  step at {r['t_step']:6.1f} s: re-peak (< 0.1 dB) {rp}, peak loss {r['max_loss_db']:.2f} dB, "
                      f"steady RMS loss {r['steady_rms_loss_db']:.4f} dB")
        out.append({'name': name, **s})
    return out


def parse_overrides(items: list[str]) -> dict[str, str]:
    overrides = {}
    for item in items:
        key, sep, value = item.partition('=')
        if not sep or not key:
            raise ConfigError(f'--set {item!r} must look like SECTION.KEY=VALUE (e.g. controller.k1=0.3)')
        overrides[key.strip()] = value.strip()
    return overrides


def command(args: argparse.Namespace) -> int:
    from antenna_es.analysis.metrics import convergence_time, final_error
    from antenna_es.core.loop import simulate
    from antenna_es.core.scenario import load_scenario

    if args.out is not None and args.out.suffix not in ('.json', '.npz'):
        raise ConfigError(f'--out {args.out} must end in .json or .npz')
    if args.out is not None and not args.out.parent.exists():
        args.out.parent.mkdir(parents=True, exist_ok=True)
    if args.scheduler is not None and not args.grid:
        raise ConfigError('--scheduler goes with --grid (the other postures run as one batch in this process)')
    scn = load_scenario(args.scenario, parse_overrides(args.set))
    names, thetas = [], []
    postures = list(scn.postures) if 'all' in args.posture else args.posture
    for name in postures:
        names.append(name)
        thetas.append(scn.posture(name))
    for i, th in enumerate(args.theta0):
        names.append(f'theta0_{i}')
        thetas.append(np.asarray(th))
    if args.grid:
        axis = np.linspace(-np.pi, np.pi, args.grid)
        g1, g2 = np.meshgrid(axis, axis, indexing='ij')
        for a, b in zip(g1.ravel(), g2.ravel()):
            names.append(f'grid_{a:+.3f}_{b:+.3f}')
            thetas.append(np.array([a, b]))
    if not thetas:
        names, thetas = ['initial'], [np.asarray(scn.initial_position)]
    theta0 = np.stack(thetas)
    duration = args.duration or scn.duration
    print(f'simulating {len(theta0)} posture(s) of scenario {scn.name!r} for {duration:g} s '
          f'({scn.rate_hz:g} Hz law, {scn.physics_rate_hz:g} Hz RK4)', file=sys.stderr)
    shown = [-1]

    def progress(frac):
        if int(frac * 10) != shown[0]:
            shown[0] = int(frac * 10)
            print(f'  {frac * 100:5.1f} %', file=sys.stderr, flush=True)

    t0 = time.perf_counter()
    if args.grid:
        from antenna_es.study_dask import simulate_batch
        res = simulate_batch(scn, theta0, duration, args.record_every, args.scheduler or 'local',
                             lambda s: print(s, file=sys.stderr, flush=True), progress)
    else:
        res = simulate(scn, theta0, duration=duration, record_every=args.record_every, progress=progress)
    wall = time.perf_counter() - t0
    err = res.error()
    rows = []
    for b, name in enumerate(names):
        bad = np.flatnonzero(~np.isfinite(err[:, b]).all(axis=-1))
        if bad.size:                 # the state blew up: no final error to speak of
            rows.append({'name': name, 'theta0': theta0[b].tolist(), 'final_error': None, 't_converge': None,
                         'diverged_at': float(res.t[bad[0]])})
            continue
        tc = convergence_time(res.t, np.linalg.norm(err[:, b], axis=-1), tol=args.tol)
        rows.append({'name': name, 'theta0': theta0[b].tolist(),
                     'final_error': np.asarray(final_error(res.t, err[:, b], window=min(10.0, duration))).tolist(),
                     't_converge': tc})
    converged = sum(r['t_converge'] is not None for r in rows)
    diverged = sum('diverged_at' in r for r in rows)
    steps = res.steps * len(theta0)
    summary = {'scenario': scn.name, 'duration_s': duration, 'postures': len(rows), 'converged': converged,
               'wall_s': wall, 'trajectory_steps_per_s': steps / wall, 'runs': rows}
    for r in rows[:10]:
        if 'diverged_at' in r:
            print(f"{r['name']:24} DIVERGED: state not finite from t = {r['diverged_at']:.3f} s")
            continue
        tc = '-' if r['t_converge'] is None else f"{r['t_converge']:.2f} s"
        print(f"{r['name']:24} final error ({r['final_error'][0]:+.4f}, {r['final_error'][1]:+.4f}) rad  "
              f"t_converge {tc}")
    if len(rows) > 10:
        print(f'... {len(rows) - 10} more')
    print(f'{converged}/{len(rows)} converged (|θ − θd| ≤ {args.tol} rad)'
          f'{f", {diverged} diverged" if diverged else ""}; {wall:.2f} s wall, '
          f'{steps / wall:.3g} trajectory-steps/s')
    if res.mode is not None:                 # the pointing modes' switches (core.pointing)
        for r, events in zip(rows, res.mode_events):
            r['modes'] = [{'t': float(t), 'mode': mode, 'why': why} for t, mode, why in events]
        for r in rows[:10]:
            print(f"{r['name']:24} modes " + ' → '.join(f"{e['mode']} ({e['t']:.2f} s)" for e in r['modes']))
    if scn.power.model != 'paper':
        summary['tracking'] = _tracking(scn, res, names)
    if args.out is not None:
        if args.out.suffix == '.json':
            args.out.write_text(json.dumps(summary, indent=2, allow_nan=False) + '\n')
        else:
            np.savez_compressed(args.out, t=res.t, theta=res.theta, theta_dot=res.theta_dot, tau=res.tau,
                                power=res.power, source_theta=res.source_theta, names=np.array(names),
                                summary=json.dumps(summary), **({} if res.mode is None else {'mode': res.mode}))
        print(f'wrote {args.out}')
    return 0
