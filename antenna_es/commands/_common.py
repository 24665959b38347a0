"""Argument helpers shared by the subcommands: checked numbers and paths."""
from __future__ import annotations

import argparse
import math
from pathlib import Path


def finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a number') from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f'{text!r} is not finite; a finite number is required')
    return value


def positive_float(text: str) -> float:
    value = finite_float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f'{text!r} must be > 0')
    return value


def positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a whole number') from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f'{text!r} must be >= 1')
    return value


def writable_dir(text: str) -> Path:
    """An output directory that exists and is writable or can be created."""
    path = Path(text)
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / '.antenna_es_write_test'
        probe.write_bytes(b'')
        probe.unlink()
    except OSError as exc:
        raise argparse.ArgumentTypeError(f'{text!r} is not a writable directory ({exc.strerror})') from None
    return path


def scheduler(text: str) -> str:
    """``--scheduler``: serial, local or a Dask scheduler address (antenna_es.study_dask)."""
    from antenna_es.errors import ConfigError
    from antenna_es.study_dask import check_scheduler
    try:
        return check_scheduler(text)
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix('--scheduler ')) from None


def add_scheduler_argument(p: argparse.ArgumentParser, what: str, default: str | None = 'local') -> None:
    p.add_argument('--scheduler', type=scheduler, default=default, metavar='serial|local|ADDRESS',
                   help=f'where the {what} run: serial (this process), local (a Dask LocalCluster, one '
                   f'worker process per core; the default) or a Dask scheduler address such as '
                   f'tcp://host:8786 (docs/studies.md)')
