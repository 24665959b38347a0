"""``antenna-es reproduce``: the paper's Section 4, headless."""
from __future__ import annotations

import argparse
from pathlib import Path

from antenna_es.commands._common import positive_float, writable_dir

EXAMPLES = """examples:
  antenna-es reproduce --out out/paper               # 100 s, three postures, figures
  antenna-es reproduce --out /tmp/p --duration 30 --no-figures
"""


def register(sub) -> None:
    p = sub.add_parser('reproduce', help="the paper's Section 4 simulation (headless): metrics.json + figures",
                       description="Simulate the paper's Section 4 (postures blue, red, yellow; ε = 0.01, "
                       "k1 = 0.2, k2 = 0.1; 500 Hz controller, 1 kHz RK4 plant) and write DIR/metrics.json, "
                       "the paper's two figures and an averaged-vs-closed-loop overlay.",
                       epilog=EXAMPLES, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--out', type=writable_dir, default=Path('out/reproduce'), metavar='DIR',
                   help='output directory (default: out/reproduce)')
    p.add_argument('--duration', type=positive_float, default=None, metavar='S',
                   help='simulated time in s (default: the paper\'s 100)')
    p.add_argument('--no-figures', action='store_true', help='write metrics.json only')
    p.add_argument('--quiet', action='store_true', help='no progress output')
    p.set_defaults(func=command)


def command(args: argparse.Namespace) -> int:
    from antenna_es.reproduce import format_summary, reproduce
    metrics = reproduce(args.out, duration=args.duration, figures=not args.no_figures, quiet=args.quiet)
    print(format_summary(metrics))
    figures = f' and {len(metrics["figures"])} figures' if 'figures' in metrics else ''
    print(f'wrote {args.out / "metrics.json"}{figures}')
    return 0
