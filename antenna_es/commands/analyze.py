"""``antenna-es analyze``: metrics, figures and CSVs from one or more bags."""
from __future__ import annotations

import argparse
from pathlib import Path

EXAMPLES = """examples:
  antenna-es analyze bags/run1                        # table + out/analysis/analysis.json + figures
  antenna-es analyze bags/run1 bags/run2 --out cmp    # two runs overlaid in each figure
  antenna-es analyze bags/run1 --csv --out run1       # also run1/<bag>/<topic>.csv
"""


def register(sub) -> None:
    p = sub.add_parser('analyze', help='metrics, figures and CSVs from recorded bags',
                       description='Read rosbag2 bags (recorded by `antenna-es run` or any recorder using the '
                       'default topics) and print a metrics table: convergence time, final and RMS pointing '
                       'error (and loss in dB for dB patterns), torque RMS/peak, achieved controller rate and '
                       'jitter, per-topic counts, gaps and missing samples (simulated time for lockstep bags, '
                       'wall time otherwise; the output says which).  Writes DIR/analysis.json and PNG figures '
                       'with all bags overlaid.  A truncated bag is reported with the `antenna-es bag recover` to run.',
                       epilog=EXAMPLES, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('bags', nargs='+', type=Path, metavar='BAG', help='bag directory or .mcap file')
    p.add_argument('--out', type=Path, default=Path('out/analysis'), metavar='DIR',
                   help='output directory (default: out/analysis); never inside a bag')
    p.add_argument('--csv', action='store_true', help='one CSV per topic with flattened fields, in DIR/<bag>/')
    p.add_argument('--no-figures', action='store_true', help='metrics only (no PNGs)')
    p.add_argument('--force', action='store_true', help='overwrite earlier analysis output in DIR')
    p.set_defaults(func=command)


def command(args: argparse.Namespace) -> int:
    from antenna_es.analysis.report import ANALYSIS_FILE, analyze, format_report
    result = analyze(args.bags, args.out, csv=args.csv, figures=not args.no_figures, force=args.force)
    print(format_report(result))
    n_fig = len(result.get('figures', []))
    n_csv = sum(len(v) for v in result.get('csv', {}).values())
    extra = ''.join([f', {n_fig} figures' if n_fig else '', f', {n_csv} CSV files' if n_csv else ''])
    print(f'wrote {args.out / ANALYSIS_FILE}{extra}')
    return 0
