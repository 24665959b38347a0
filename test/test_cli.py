"""The command line as a shell pipeline meets it."""
from __future__ import annotations

import os
import signal
import subprocess
import sys


def test_reader_gone_is_not_an_error():
    """`antenna-es ... | head`: output to a closed pipe ends quietly with 128+SIGPIPE, no `error:` line."""
    r, w = os.pipe()
    os.close(r)
    try:
        res = subprocess.run([sys.executable, '-m', 'antenna_es.cli', 'simulate', '--scenario', 'paper',
                              '--duration', '0.2'], stdout=w, stderr=subprocess.PIPE, text=True, timeout=120)
    finally:
        os.close(w)
    assert res.returncode == 128 + signal.SIGPIPE, res.stderr
    assert 'error:' not in res.stderr and 'Traceback' not in res.stderr


def test_bench_default_out_is_created(tmp_path, monkeypatch):
    """`antenna-es bench` without --out writes to out/bench, which it creates (argparse types a str default)."""
    from antenna_es.cli import build_parser
    monkeypatch.chdir(tmp_path)
    args = build_parser().parse_args(['bench', '--only', 'batch'])
    assert args.out == tmp_path.joinpath('out', 'bench').relative_to(tmp_path) and (tmp_path / 'out' / 'bench').is_dir()
