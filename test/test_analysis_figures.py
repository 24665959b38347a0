"""Figures: each writes a real PNG from a short simulate() run and rejects bad shapes by name."""
from __future__ import annotations

import numpy as np
import pytest

from antenna_es.analysis import figures as fig
from antenna_es.analysis.metrics import AnalysisError
from antenna_es.core import averaged as av
from antenna_es.core.geometry import angles_to_direction
from antenna_es.core.loop import simulate
from antenna_es.core.plant import initial_state
from antenna_es.core.power import cost
from antenna_es.core.scenario import load_scenario

NAMES = ('blue', 'red', 'yellow')
PNG_SIGNATURE = b'\x89PNG\r\n\x1a\n'


@pytest.fixture(scope='module')
def run():
    scn = load_scenario('paper')
    theta0 = np.array([scn.posture(n) for n in NAMES])
    return scn, simulate(scn, theta0, duration=5.0, record_every=10)


def _assert_png(path, min_bytes=10_000):
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE
    assert min_bytes < len(data) < 5_000_000
    width, height = int.from_bytes(data[16:20], 'big'), int.from_bytes(data[20:24], 'big')
    assert 400 <= width <= 3000 and 400 <= height <= 3000


def test_sphere_paths(run, tmp_path):
    _, res = run
    out = fig.sphere_paths({n: res.theta[:, i] for i, n in enumerate(NAMES)}, res.source_theta,
                           tmp_path / 'sub' / 'sphere.png')
    assert out == tmp_path / 'sub' / 'sphere.png'
    _assert_png(out)


def test_sphere_paths_without_a_source(run, tmp_path):
    _, res = run
    _assert_png(fig.sphere_paths({'red': res.theta[:, 1]}, None, tmp_path / 'sphere.png'))


def test_power_loss(run, tmp_path):
    _, res = run
    loss = {n: (res.t, res.power[:, i].max() - res.power[:, i]) for i, n in enumerate(NAMES)}
    _assert_png(fig.power_loss(loss, tmp_path / 'loss.png'))


def test_error_trajectories(run, tmp_path):
    _, res = run
    err = res.error()
    out = fig.error_trajectories({n: (res.t, err[:, i]) for i, n in enumerate(NAMES)}, tmp_path / 'err.png')
    _assert_png(out)


def test_averaged_overlay(run, tmp_path):
    scn, res = run
    src = angles_to_direction(np.asarray(scn.source.theta))
    x0 = initial_state(scn.plant, res.theta[0, 1], np.zeros(2))
    averaged = {}
    for label, corrected in (('paper eq. (averaged)', False), ('corrected', True)):
        a = av.simulate_averaged(scn.plant, scn.es, lambda th: cost(scn.power, th, src, scn.es.p0), x0,
                                 5.0, corrected, n_out=201)
        averaged[label] = (a.t, a.theta - np.asarray(scn.source.theta))
    out = fig.averaged_overlay(res.t, res.error()[:, 1], averaged, tmp_path / 'avg.png', zoom_start=3.0)
    _assert_png(out)


def test_power_and_torque(run, tmp_path):
    _, res = run
    series = {n: {'t': res.t, 'power': res.power[:, i], 'tau': res.tau[:, i]} for i, n in enumerate(NAMES)}
    _assert_png(fig.power_and_torque(series, tmp_path / 'pt.png', unit='paper'))
    _assert_png(fig.power_and_torque({'other run': series['red']}, tmp_path / 'pt1.png', unit='dBm'))


def test_running_rms_of_a_sine():
    t = np.linspace(0.0, 10.0, 10001)
    rms = fig.running_rms(t, 2.0 * np.sin(2 * np.pi * t), window=1.0)
    np.testing.assert_allclose(rms[2000:], np.sqrt(2.0), rtol=2e-3)


def test_paper_colours_and_fallback():
    assert fig.run_color('red', 5) == fig.PAPER_COLORS['red']
    assert fig.run_color('Yellow_2', 0) == fig.PAPER_COLORS['yellow']
    assert fig.run_color('grid 3', 0) not in fig.PAPER_COLORS.values()


@pytest.mark.parametrize('case, match', [
    ('sphere_theta', r"paths\['red'\] must have shape \(T, 2\)"),
    ('sphere_target', 'target_theta must have shape'),
    ('sphere_empty', 'paths must be a non-empty dict'),
    ('err_len', r"series\['red'\] err has 9 samples but its t has"),
    ('err_pair', r"series\['red'\] must be a pair \(t, err\)"),
    ('avg_shape', 'closed_loop_theta_err must have shape'),
    ('avg_label', r"averaged\['corrected'\] err has"),
    ('avg_zoom', 'zoom_start must lie in'),
    ('pt_keys', r"series\['red'\] must be a dict with keys"),
    ('pt_tau', r"series\['red'\] tau must have shape \(T, 2\)"),
    ('pt_power', r"series\['red'\] power has"),
    ('out_suffix', 'out must be a .png file path'),
    ('loss_len', r"series\['red'\] loss has 9 samples but its t has"),
    ('loss_pair', r"series\['red'\] must be a pair \(t, loss\)"),
])
def test_bad_input_names_the_argument(run, tmp_path, case, match):
    _, res = run
    t, th, err = res.t, res.theta[:, 1], res.error()[:, 1]
    good = {'t': t, 'power': res.power[:, 1], 'tau': res.tau[:, 1]}
    out = tmp_path / 'x.png'
    calls = {
        'sphere_theta': lambda: fig.sphere_paths({'red': th[:, :1]}, res.source_theta, out),
        'sphere_target': lambda: fig.sphere_paths({'red': th}, [1.0, 2.0, 3.0], out),
        'sphere_empty': lambda: fig.sphere_paths({}, res.source_theta[0], out),
        'err_len': lambda: fig.error_trajectories({'red': (t, err[:9])}, out),
        'err_pair': lambda: fig.error_trajectories({'red': err}, out),
        'avg_shape': lambda: fig.averaged_overlay(t, err[:, 0], {'corrected': (t, err)}, out),
        'avg_label': lambda: fig.averaged_overlay(t, err, {'corrected': (t[:5], err)}, out),
        'avg_zoom': lambda: fig.averaged_overlay(t, err, {'corrected': (t, err)}, out, zoom_start=99.0),
        'pt_keys': lambda: fig.power_and_torque({'red': {'t': t, 'tau': good['tau']}}, out),
        'pt_tau': lambda: fig.power_and_torque({'red': {**good, 'tau': good['tau'][:, 0]}}, out),
        'pt_power': lambda: fig.power_and_torque({'red': {**good, 'power': good['power'][1:]}}, out),
        'out_suffix': lambda: fig.error_trajectories({'red': (t, err)}, tmp_path / 'x.pdf'),
        'loss_len': lambda: fig.power_loss({'red': (t, good['power'][:9])}, out),
        'loss_pair': lambda: fig.power_loss({'red': good['power']}, out),
    }
    with pytest.raises(AnalysisError, match=match) as info:
        calls[case]()
    assert isinstance(info.value, ValueError)
    assert not out.exists()
