"""``antenna-es study``: headless batch studies and the generated results report."""
from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

from antenna_es.commands._common import positive_int, writable_dir
from antenna_es.errors import ConfigError

EXAMPLES = """examples:
  antenna-es study all --out out/studies                # everything + docs/results.md
  antenna-es study basin --out out/studies --grid 20    # a small grid
  antenna-es study basin --out /shared/run --chunk 3/20 # one job of a 20-job array
  antenna-es study basin --out /shared/run --merge      # gather the parts, figures
  antenna-es study leo_tle --out out/studies            # program track / + ES / ES alone on leo_tle
"""


def _chunk(text: str) -> tuple[int, int]:
    m = re.fullmatch(r'(\d+)/(\d+)', text)
    if not m or not (0 <= int(m.group(1)) < int(m.group(2))):
        raise argparse.ArgumentTypeError(f'{text!r} must be I/N with 0 <= I < N (e.g. 3/20)')
    return int(m.group(1)), int(m.group(2))


def register(sub) -> None:
    p = sub.add_parser('study', help='batch studies: basin, gains, compare, leo_tle, all (+ docs/results.md)',
                       description='Run a headless batch study.  Work is split into parts saved under '
                       'OUT/<study>/parts/: a rerun computes only missing parts (resumable), and '
                       '--chunk I/N runs every N-th part from I, so N machines or jobs can share a study '
                       'without code changes; --merge (or a full run) then writes the figures and JSON.',
                       epilog=EXAMPLES, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('name', choices=['basin', 'gains', 'compare', 'leo_tle', 'all'])
    p.add_argument('--out', type=writable_dir, default=Path('out/studies'), metavar='DIR')
    p.add_argument('--grid', type=positive_int, default=100, metavar='N', help='basin grid N x N (default 100)')
    p.add_argument('--chunks', type=positive_int, default=20, metavar='K', help='basin parts (default 20)')
    p.add_argument('--chunk', type=_chunk, metavar='I/N', help='run only every N-th part starting at I')
    p.add_argument('--merge', action='store_true', help='only merge existing parts and make the outputs')
    p.add_argument('--report', type=Path, default=Path('docs/results.md'), metavar='FILE',
                   help='where `study all` writes the report (default docs/results.md)')
    p.set_defaults(func=command)


def command(args: argparse.Namespace) -> int:
    from antenna_es import study_report as rep
    from antenna_es.studies import BasinSpec, GainsSpec, run_study
    basin = BasinSpec(n=args.grid, chunks=min(args.chunks, args.grid * args.grid))
    gains = GainsSpec()
    names = ['basin', 'gains', 'compare'] if args.name == 'all' else [args.name]
    if args.name == 'all' and args.chunk:
        raise ConfigError('--chunk goes with one study (basin, gains, compare or leo_tle), not all')
    for name in names:
        if not args.merge:
            run_study(name, args.out, basin, gains, chunk=args.chunk)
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
        elif name == 'gains':
            results[name] = rep.gains_outputs(args.out, gains)
            print(f"gains: corrected averaged offset within {results[name]['worst_rel_error'] * 100:.0f} % "
                  f"of the closed loop; {results[name]['figure']}")
        elif name == 'leo_tle':
            results[name] = rep.leo_tle_outputs(args.out)
            r = results[name]
            print(r['table'])
            for what, frac, since in (('samples', r['fraction_below_both'], r['below_both_from_s']),
                                      (f"{r['block_s']:g} s blocks of RMS loss", r['fraction_blocks_below_both'],
                                       r['blocks_below_both_from_s'])):
                when = 'not at the end' if since is None else f'from t = {since:.2f} s on'
                print(f'program track + ES below both others in {frac * 100:.1f} % of the {what}, {when}')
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
