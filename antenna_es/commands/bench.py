"""``antenna-es bench``: measured figures next to a baseline from the same run."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from antenna_es.commands._common import writable_dir
from antenna_es.errors import ConfigError

EXAMPLES = """examples:
  antenna-es bench --quick                 # reduced sizes, under 2 minutes
  antenna-es bench --out out/bench         # full run, writes out/bench/bench.json
  antenna-es bench --only batch
"""


class _Help(argparse.RawDescriptionHelpFormatter):
    """Lists the benchmarks above the examples; imports them only when help is shown."""

    def add_text(self, text: str | None) -> None:
        if text is EXAMPLES:
            from antenna_es import bench
            registry = bench.load_plugins()
            width = max(map(len, registry))
            text = ('benchmarks (in the order they run):\n'
                    + ''.join(f'  {name:{width}}  {bench.summary(name)}\n' for name in registry) + '\n' + EXAMPLES)
        super().add_text(text)


def register(sub) -> None:
    p = sub.add_parser('bench', help='run the benchmarks; table + DIR/bench.json',
                       description='Run the performance benchmarks, each next to a baseline measured in '
                       'the same run, print a table and write DIR/bench.json.',
                       epilog=EXAMPLES, formatter_class=_Help)
    p.add_argument('--quick', action='store_true', help='reduced sizes (CI smoke run)')
    p.add_argument('--out', type=writable_dir, default='out/bench', metavar='DIR')
    p.add_argument('--only', action='append', default=[], metavar='NAME',
                   help='run only this benchmark (repeatable; the names are listed below)')
    p.add_argument('--markdown', type=Path, metavar='FILE', help='also write the table as markdown '
                   '(BENCHMARKS.md)')
    p.set_defaults(func=command)


def command(args: argparse.Namespace) -> int:
    from antenna_es import bench
    bench.load_plugins()
    unknown = [n for n in args.only if n not in bench.REGISTRY]
    if unknown:
        raise ConfigError(f'unknown benchmark(s) {", ".join(unknown)}; allowed: {", ".join(bench.REGISTRY)}')
    doc = bench.run(args.only or None, args.quick, progress=lambda s: print(s, file=sys.stderr, flush=True))
    print(bench.format_rows(doc['rows']))
    path = args.out / 'bench.json'
    path.write_text(json.dumps(doc, indent=2) + '\n')
    print(f'wrote {path}')
    if args.markdown:
        argv = ' '.join(['antenna-es bench'] + (['--quick'] if args.quick else [])
                        + [f'--only {n}' for n in args.only])
        args.markdown.write_text(bench.markdown(doc, argv))
        print(f'wrote {args.markdown}')
    return 0
