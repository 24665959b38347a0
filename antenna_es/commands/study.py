"""``antenna-es study``: headless batch studies and the generated results report."""
from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

from antenna_es.commands._common import add_scheduler_argument, finite_float, positive_float, positive_int, writable_dir
from antenna_es.errors import ConfigError

EXAMPLES = """examples:
  antenna-es study all --out out/studies                # everything + docs/results.md
  antenna-es study basin --out out/studies --grid 20    # a small grid
  antenna-es study basin --out /shared/run --chunk 3/20 # one job of a 20-job array
  antenna-es study basin --out /shared/run --merge      # gather the parts, figures
  antenna-es study basin --out out/studies --scheduler serial               # in this process, no Dask
  antenna-es study basin --out /shared/run --scheduler tcp://headnode:8786  # on a running Dask cluster
  antenna-es study latency --out out/studies            # convergence vs receiver latency and rate
  antenna-es study latency --out out/studies --epsilons 0.01,0.02 --latencies-ms 0,4,8,12,16 --rates 25,50,100
  antenna-es study leo_tle --out out/studies            # program track / + ES / ES alone on leo_tle
  antenna-es study leo_tle_loss --out out/studies       # the same pass with the beacon lost for 30 s
"""


def _number_list(item, what: str):
    def parse(text: str) -> tuple:
        values = []
        for part in text.split(','):
            try:
                values.append(item(part.strip()))
            except argparse.ArgumentTypeError as exc:
                raise argparse.ArgumentTypeError(f'{what}: {exc}') from None
        if not values or len(set(values)) != len(values):
            raise argparse.ArgumentTypeError(f'{what}: {text!r} must be distinct comma-separated numbers')
        return tuple(sorted(values))
    return parse


def _non_negative(text: str) -> float:
    value = finite_float(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f'{text!r} must be >= 0')
    return value


def _chunk(text: str) -> tuple[int, int]:
    m = re.fullmatch(r'(\d+)/(\d+)', text)
    if not m or not (0 <= int(m.group(1)) < int(m.group(2))):
        raise argparse.ArgumentTypeError(f'{text!r} must be I/N with 0 <= I < N (e.g. 3/20)')
    return int(m.group(1)), int(m.group(2))


def register(sub) -> None:
    p = sub.add_parser('study', help='batch studies: basin, gains, compare, latency, leo_tle(_loss), all '
                       '(+ docs/results.md)',
                       description='Run a headless batch study.  Work is split into parts saved under '
                       'OUT/<study>/parts/: a rerun computes only missing parts (resumable), and '
                       '--chunk I/N runs every N-th part from I, so N machines or jobs can share a study '
                       'without code changes; --merge (or a full run) then writes the figures and JSON.',
                       epilog=EXAMPLES, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('name', choices=['basin', 'gains', 'compare', 'latency', 'leo_tle', 'leo_tle_loss', 'all'],
                   help='latency: convergence over (ε, receiver latency) and (ε, reporting rate) next to '
                   'the delayed averaged system (docs/averaging.md); not part of all')
    p.add_argument('--out', type=writable_dir, default=Path('out/studies'), metavar='DIR')
    p.add_argument('--grid', type=positive_int, default=100, metavar='N', help='basin grid N x N (default 100)')
    p.add_argument('--chunks', type=positive_int, default=20, metavar='K', help='basin parts (default 20)')
    p.add_argument('--chunk', type=_chunk, metavar='I/N', help='run only every N-th part starting at I')
    p.add_argument('--merge', action='store_true', help='only merge existing parts and make the outputs')
    add_scheduler_argument(p, 'parts')
    p.add_argument('--report', type=Path, default=Path('docs/results.md'), metavar='FILE',
                   help='where `study all` writes the report (default docs/results.md)')
    g = p.add_argument_group('latency study')
    g.add_argument('--epsilons', type=_number_list(positive_float, '--epsilons'), metavar='E,E,..',
                   help='dither ε values, s (default 0.005,0.0075,0.01,0.015,0.02)')
    g.add_argument('--latencies-ms', type=_number_list(_non_negative, '--latencies-ms'), metavar='MS,..',
                   help='receiver latencies, ms (default 0,4,...,80)')
    g.add_argument('--rates', type=_number_list(positive_float, '--rates'), metavar='HZ,..',
                   help='receiver reports per second, at most the 500 Hz control rate '
                   '(default 10,15,20,30,50,75,100,150,250)')
    g.add_argument('--duration', type=positive_float, metavar='S', help='s per closed-loop run (default 100)')
    p.set_defaults(func=command)


def command(args: argparse.Namespace) -> int:
    from antenna_es import study_report as rep
    from antenna_es.studies import BasinSpec, GainsSpec, run_study
    basin = BasinSpec(n=args.grid, chunks=min(args.chunks, args.grid * args.grid))
    gains = GainsSpec()
    latency = _latency_spec(args)
    names = ['basin', 'gains', 'compare'] if args.name == 'all' else [args.name]
    if args.name == 'all' and args.chunk:
        raise ConfigError('--chunk goes with one study (basin, gains, compare, latency or leo_tle), not all')
    if not args.merge:
        from antenna_es.study_dask import client_for
        with client_for(args.scheduler) as client:            # one cluster for every study of the run
            for name in names:
                run_study(name, args.out, basin, gains, chunk=args.chunk, latency=latency,
                          scheduler=client or 'serial')
    if args.chunk:
        print(f'done: parts {args.chunk[0]}/{args.chunk[1]} of {args.name} in {args.out}; '
              f'merge with: antenna-es study {args.name} --out {args.out} --merge')
        return 0
    results = {}
    for name in names:
        if name == 'basin':
            results[name] = rep.basin_outputs(args.out, basin)
            print(f"basin: {results[name]['summary']['fraction_converged'] * 100:.1f} % of "
                  f"{basin.n}x{basin.n} converge; {results[name]['figure']}")
        elif name == 'latency':
            results[name] = res = rep.latency_outputs(args.out, latency)
            print(_latency_lines(res))
        elif name == 'gains':
            results[name] = rep.gains_outputs(args.out, gains)
            print(f"gains: corrected averaged offset within {results[name]['worst_rel_error'] * 100:.0f} % "
                  f"of the closed loop; {results[name]['figure']}")
        elif name in ('leo_tle', 'leo_tle_loss'):
            results[name] = rep.leo_tle_outputs(args.out, name)
            r = results[name]
            print(r['table'])
            for what, frac, since in (('samples', r['fraction_below_both'], r['below_both_from_s']),
                                      (f"{r['block_s']:g} s blocks of RMS loss", r['fraction_blocks_below_both'],
                                       r['blocks_below_both_from_s'])):
                when = 'not at the end' if since is None else f'from t = {since:.2f} s on'
                print(f'program track + ES below both others in {frac * 100:.1f} % of the {what}, {when}')
            for miss in r['blocks_not_below'][:10]:
                print(f"  not below at {miss['start_s']:.0f} s: {miss['program_es_db']:.4f} dB against "
                      f"{miss['best_other_db']:.4f} dB")
            print(r['figure'])
        else:
            results[name] = rep.compare_outputs(args.out)
            print(results[name]['table'])
    if args.name == 'all':
        cmd = [f'antenna-es study all --out {args.out}' + (f' --grid {args.grid}' if args.grid != 100 else '')]
        doc = rep.write_results_md(args.out, args.report, results['basin'], results['gains'],
                                   results['compare'], cmd)
        print(f'wrote {doc}', file=sys.stderr)
    return 0


def _latency_spec(args: argparse.Namespace):
    """The latency study's grid from the options (defaults: LatencySpec's)."""
    from antenna_es.study_latency import LatencySpec
    given = {'epsilons': args.epsilons, 'rates': args.rates, 'duration': args.duration,
             'latencies': None if args.latencies_ms is None else tuple(v / 1e3 for v in args.latencies_ms)}
    if args.name != 'latency':
        extra = [f'--{k.replace("_", "-")}' for k, v in vars(args).items()
                 if k in ('epsilons', 'latencies_ms', 'rates', 'duration') and v is not None]
        if extra:
            raise ConfigError(f'{", ".join(extra)} go(es) with `study latency`, not `study {args.name}`')
    spec = LatencySpec(**{k: v for k, v in given.items() if v is not None})
    control = 500.0                                       # the paper scenario's law rate
    too_fast = [r for r in spec.rates if r > control]
    if too_fast:
        raise ConfigError(f'--rates: {too_fast[0]:g} Hz is above the {control:g} Hz control rate; '
                          f'a receiver reports at most once per sample')
    return spec


def _latency_lines(res: dict) -> str:
    s = res['summary']
    lines = [f"latency: predicted stability agrees with the closed loop in {s['delay']['agree']}/"
             f"{s['delay']['cells']} (ε, latency) cells and {s['rate']['agree']}/{s['rate']['cells']} "
             f"(ε, rate) cells; offsets median {s['offset']['median_rel_error'] * 100:.1f} % off"
             if s['offset']['cells'] else 'latency: no converging cell', f"  figure {res['figure']}",
             f"  grid {res['csv']}, {res['json']}"]
    return '\n'.join(lines)
