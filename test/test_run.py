"""``antenna-es run`` end to end: real processes, a bag, the summary; bad input fails fast."""
from __future__ import annotations

import subprocess
import sys
import time

import pytest

CLI = [sys.executable, '-m', 'antenna_es.cli']


def _run(args: list[str], timeout: float) -> subprocess.CompletedProcess:
    return subprocess.run(CLI + ['run', *args], capture_output=True, text=True, timeout=timeout)


def test_run_paper_converges(tmp_path):
    out = tmp_path / 'bags' / 'paper_red'
    res = _run(['--scenario', 'paper', '--posture', 'red', '--duration', '60', '--out', str(out)], timeout=170)
    assert res.returncode == 0, res.stderr[-4000:]
    assert (out / 'metadata.yaml').is_file()
    text = res.stdout
    assert 'real-time factor' in text and 'convergence' in text
    line = next(ln for ln in text.splitlines() if ln.startswith('convergence'))
    assert 'not reached' not in line, text
    conv = float(line.split(':')[-1].strip().split()[0])
    assert conv < 60.0
    final = float(text.split('final error |θ − θd| = ')[1].split()[0])
    assert final <= 0.05
    assert '/joint_states 30000' in text and '/received_power 30000' in text
    assert 't = ' in res.stderr                  # progress on stderr
    from antenna_es.bag.reader import BagReader
    with BagReader(out) as bag:
        custom = bag.custom_data
    assert custom['scenario'] == 'paper' and custom['mode'] == 'lockstep' and 'scenario_yaml' in custom


def test_run_bad_parameter_fails_fast(tmp_path):
    t0 = time.monotonic()
    res = _run(['--duration', '5', '--out', str(tmp_path / 'b'), '-p', 'es_controller.epsilon:=-0.5'], timeout=60)
    assert res.returncode == 2
    assert 'es_controller' in res.stderr and "'epsilon'" in res.stderr and '> 0' in res.stderr
    assert 'Traceback' not in res.stderr
    assert time.monotonic() - t0 < 30


@pytest.mark.parametrize('args, words', [
    (['-p', 'es_controller.k11:=0.3'], ['k11', 'has no parameter']),
    (['-p', 'nobody.k1:=0.3'], ['nobody', 'unknown node']),
    (['--scenario', 'no_such_scenario'], ['no_such_scenario']),
    (['--posture', 'green'], ['green', 'allowed']),
])
def test_run_bad_input_one_error_line(tmp_path, args, words):
    res = _run(['--duration', '1', '--out', str(tmp_path / 'b'), *args], timeout=60)
    assert res.returncode == 2
    assert all(w in res.stderr for w in words), res.stderr
    assert 'Traceback' not in res.stderr


def test_run_refuses_existing_out(tmp_path):
    out = tmp_path / 'exists'
    out.mkdir()
    res = _run(['--duration', '1', '--out', str(out)], timeout=60)
    assert res.returncode == 2 and 'exists' in res.stderr


def test_run_help_has_examples():
    res = subprocess.run(CLI + ['run', '--help'], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0 and 'examples:' in res.stdout and '--posture' in res.stdout
