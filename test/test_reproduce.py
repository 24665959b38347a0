"""`antenna-es reproduce` and `simulate`: the paper's Section 4 and bad input."""
import json
import subprocess
import sys

import numpy as np
import pytest

from antenna_es.cli import main


def test_paper_reproduction_converges_within_60_s(tmp_path, capsys):
    assert main(['reproduce', '--out', str(tmp_path), '--duration', '60', '--no-figures', '--quiet']) == 0
    m = json.loads((tmp_path / 'metrics.json').read_text())
    assert set(m['postures']) == {'blue', 'red', 'yellow'}
    for name, p in m['postures'].items():
        assert p['t_converge'] is not None and p['t_converge'] <= 60.0, name
        assert len(p['final_error']) == 2
        assert np.linalg.norm(p['final_error']) <= 0.05
    assert m['predicted_steady_offset']['paper_averaged'][0] == pytest.approx(0.0, abs=1e-9)
    assert m['predicted_steady_offset']['corrected_averaged'][0] < -0.03
    out = capsys.readouterr().out
    assert 'blue' in out and 'corrected' in out


def test_reproduce_writes_the_figures(tmp_path):
    assert main(['reproduce', '--out', str(tmp_path), '--duration', '5', '--quiet']) == 0
    pngs = sorted(p.name for p in tmp_path.glob('*.png'))
    assert pngs == ['averaged_vs_closed_loop.png', 'fig2_paths_on_sphere.png', 'fig3_error_trajectories.png',
                    'power_and_torque.png']
    for name in pngs:
        data = (tmp_path / name).read_bytes()
        assert data[:8] == b'\x89PNG\r\n\x1a\n' and len(data) > 10_000


def test_simulate_batch_json(tmp_path):
    out = tmp_path / 'b.json'
    assert main(['simulate', '--posture', 'red', '--theta0', '0.8', '1.5', '--duration', '20',
                 '--out', str(out)]) == 0
    s = json.loads(out.read_text())
    assert [r['name'] for r in s['runs']] == ['red', 'theta0_0']
    assert s['runs'][1]['t_converge'] is not None          # starts 0.07 rad from θd


def test_simulate_names_a_diverged_posture(tmp_path, capsys):
    out = tmp_path / 'd.json'
    assert main(['simulate', '--posture', 'red', '--duration', '12', '--set', 'receiver.latency_s=0.02',
                 '--out', str(out)]) == 0
    run = json.loads(out.read_text())['runs'][0]
    assert run['final_error'] is None and 0 < run['diverged_at'] < 12
    assert 'DIVERGED: state not finite from t = ' in capsys.readouterr().out


@pytest.mark.parametrize('argv, needle', [
    (['simulate', '--scenario', 'nonexistent'],
     "scenario 'nonexistent' is unknown; allowed: acquire_ku, depoint, dropout"),
    (['simulate', '--set', 'controller.epsilon=0'], 'epsilon must be a finite number > 0'),
    (['simulate', '--set', 'controller.epsilon=-0.01'], 'epsilon'),
    (['simulate', '--set', 'controller.k1=-1'], 'k1 must be a finite number >= 0'),
    (['simulate', '--set', 'controller.dither=wobble'], "dither 'wobble' is unknown"),
    (['simulate', '--set', 'plant.model=flexible'], "plant model 'flexible' is unknown"),
    (['simulate', '--set', 'plant.bogus=1'], 'unknown key(s) bogus'),
    (['simulate', '--theta0', 'nan', '0'], "'nan' is not finite"),
    (['simulate', '--duration', 'inf'], "'inf' is not finite"),
    (['simulate', '--duration', '-1'], 'must be > 0'),
    (['simulate', '--posture', 'green'], "posture 'green' is unknown"),
    (['simulate', '--set', 'receiver.latency_s=-1'], 'receiver.latency_s must be a finite number >= 0, got -1'),
    (['simulate', '--set', 'receiver.rate_hz=600'], 'receiver.rate_hz (600) must be at most the sample rate'),
    (['reproduce', '--out', '/proc/antenna_es_cannot_write_here'], 'is not a writable directory'),
    (['reproduce', '--duration', '0'], 'must be > 0'),
])
def test_bad_arguments_give_one_error_line_and_exit_2(argv, needle):
    proc = subprocess.run([sys.executable, '-m', 'antenna_es.cli', *argv], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2, proc.stderr
    errors = [line for line in proc.stderr.splitlines() if line.startswith('error:')]
    assert len(errors) == 1 and needle in errors[0], proc.stderr
    assert 'Traceback' not in proc.stderr


def test_help_has_examples():
    for cmd in ('reproduce', 'simulate'):
        proc = subprocess.run([sys.executable, '-m', 'antenna_es.cli', cmd, '--help'], capture_output=True,
                              text=True, timeout=60)
        assert proc.returncode == 0 and 'examples:' in proc.stdout
