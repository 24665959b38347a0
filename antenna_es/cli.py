"""The ``antenna-es`` command.

Each subcommand lives in ``antenna_es/commands/<name>.py`` and exposes
``register(subparsers)`` (adds its parser, sets ``func``) and a plain
``command(args) -> int``.  Modules are found automatically, so adding a
subcommand touches no shared file.  Bad input: one ``error: ...`` line on
stderr and exit code 2, never a traceback.
"""
from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import re
import signal
import sys

from antenna_es import __version__, commands
from antenna_es.errors import AntennaEsError

EPILOG = """examples:
  antenna-es run                                  # the paper scenario as a SIL run (bags/)
  antenna-es reproduce --out out/paper            # the paper's Section 4, headless
  antenna-es simulate --scenario paper --grid 10  # headless batch of postures
  antenna-es tune --scenario ku_receiver          # ε, k1, k2 for a scenario, checked in closed loop
  antenna-es <command> --help                     # more on one command
"""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:          # one line, exit 2 (argparse's default is 2 too)
        self.print_usage(sys.stderr)
        print(f'error: {self._with_form(message)}', file=sys.stderr)
        raise SystemExit(2)

    def _with_form(self, message: str) -> str:
        """argparse's "expected 2 arguments" plus the option's form, e.g. ``(--source TH1 TH2)``."""
        match = re.fullmatch(r'argument (\S+): expected .* arguments?', message)
        for action in self._actions if match else ():
            if '/'.join(action.option_strings) == match.group(1) and isinstance(action.metavar, tuple):
                return f'{message} ({action.option_strings[-1]} {" ".join(action.metavar)})'
        return message

    def parse_args(self, args=None, namespace=None):  # type: ignore[override]
        """As argparse, but a value too many after a fixed-count option (``--source 1 2 3``) says so."""
        argv = sys.argv[1:] if args is None else list(args)
        parsed, extras = self.parse_known_args(argv, namespace)
        if extras:
            sub = self
            for action in self._actions:
                if isinstance(action, argparse._SubParsersAction):
                    sub = action.choices.get(getattr(parsed, action.dest, None), self)
            sub.error(f'unrecognized arguments: {" ".join(extras)}{_count_hint(sub, argv, extras[0])}')
        return parsed


def _count_hint(parser: argparse.ArgumentParser, argv: list[str], extra: str) -> str:
    """`` (--source takes 2 values: --source TH1 TH2)`` if ``extra`` follows such an option's values."""
    k = len(argv) - 1 - argv[::-1].index(extra) if extra in argv else -1
    j = k - 1
    while j >= 0 and not (argv[j].startswith('-') and not re.fullmatch(r'-[\d.eE+-]+', argv[j])):
        j -= 1
    for action in parser._actions if j >= 0 else ():
        if argv[j] in action.option_strings and isinstance(action.metavar, tuple) and \
                k - j - 1 == action.nargs:
            return f' ({argv[j]} takes {action.nargs} values: {argv[j]} {" ".join(action.metavar)})'
    return ''


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog='antenna-es', description='Extremum-seeking antenna pointing: SIL runs, '
                     'headless simulation, bags, analysis.', epilog=EPILOG,
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--version', action='version', version=f'antenna-es {__version__}')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND', parser_class=_Parser)
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        if info.name.startswith('_'):
            continue
        module = importlib.import_module(f'antenna_es.commands.{info.name}')
        module.register(sub)
    return parser


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised like Ctrl-C so every ``with Graph()`` stops its nodes on the way out (the
    default action would end this process at once and leave them running)."""


def _terminate(signum: int, _frame: object) -> None:
    raise Terminated


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, 'func', None):
        parser.print_help()
        return 2
    if signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
        signal.signal(signal.SIGTERM, _terminate)
    try:
        return int(args.func(args) or 0)
    except AntennaEsError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    except BrokenPipeError:                      # `antenna-es ... | head`: the reader left, not an error
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())   # no second EPIPE at exit
        return 128 + signal.SIGPIPE
    except OSError as exc:                       # unwritable output, missing input file, ...
        where = f': {exc.filename}' if exc.filename else ''
        print(f'error: {exc.strerror or exc}{where}', file=sys.stderr)
        return 2
    except Terminated:
        print('terminated', file=sys.stderr)
        return 128 + signal.SIGTERM
    except KeyboardInterrupt:
        print('interrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
