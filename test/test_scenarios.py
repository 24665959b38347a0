"""The shipped scenarios load, run headless, and do what their files claim."""
import numpy as np
import pytest
from numpy.testing import assert_allclose

from antenna_es.analysis.tracking import pointing_loss_series, repeak_report, tracking_summary
from antenna_es.core.geometry import angles_to_direction
from antenna_es.core.loop import simulate
from antenna_es.core.power import pointing_error
from antenna_es.core.scenario import load_scenario, scenario_names


def test_every_scenario_is_listed():
    assert {'paper', 'ku_1m2', 'depoint', 'leo_pass', 'fading', 'dropout', 'ku_receiver'} <= set(scenario_names())


@pytest.mark.parametrize('name', ['paper', 'ku_1m2', 'depoint', 'leo_pass', 'fading', 'dropout', 'ku_receiver',
                                  'leo_tle'])
def test_each_scenario_runs_headless_for_a_short_time(name):
    scn = load_scenario(name)
    res = simulate(scn, duration=2.0, record_every=10)
    assert np.all(np.isfinite(res.theta)) and np.all(np.isfinite(res.power))
    assert res.steps == int(round(2.0 * scn.physics_rate_hz))


def _loss(scn, res):
    dirs = np.stack([scn.source.direction_at(t) for t in res.t])
    return pointing_loss_series(res.theta[:, 0], dirs, scn.power.beamwidth)


@pytest.mark.parametrize('name', ['depoint', 'ku_receiver'])
def test_depoint_repeaks_in_all_four_directions(name):
    """ku_receiver: the same steps behind a 100 Hz receiver with 30 ms latency and a 10 ms filter, with the
    law antenna-es tune chose for it."""
    scn = load_scenario(name)
    if name == 'ku_receiver':
        assert not scn.receiver.ideal and scn.source.steps == load_scenario('depoint').source.steps
    res = simulate(scn, record_every=5)
    alpha, loss = _loss(scn, res)
    steps = [s[0] for s in scn.source.steps]
    # each step costs the 2 dB it claims (loss just after the step, before the antenna moves)
    for t_step in steps:
        i = np.searchsorted(res.t, t_step)
        assert 1.8 <= loss[i] <= 2.6
    rows = repeak_report(res.t, loss, steps)
    for row, direction in zip(rows, ('+θ1', '−θ1', '+θ2', '−θ2')):
        assert row['repeak_s'] is not None and row['repeak_s'] < 20.0, (direction, row)
        assert row['steady_rms_loss_db'] <= 0.1, (direction, row)


def test_ku_1m2_converges_to_low_loss():
    scn = load_scenario('ku_1m2')
    res = simulate(scn, duration=30.0, record_every=5)
    alpha, loss = _loss(scn, res)
    late = res.t >= 20.0
    assert np.sqrt(np.mean(loss[late] ** 2)) < 0.1


def _off_beam_starts(scn, radii):
    """Postures ``radii`` beamwidths off the source in 8 directions (rows: radius-major)."""
    src = np.array(scn.source.theta)
    ang = np.linspace(0.0, 2 * np.pi, 8, endpoint=False)
    offs = [r * scn.power.beamwidth * np.stack([np.cos(ang), np.sin(ang) / np.sin(src[0])], axis=1) for r in radii]
    return src + np.concatenate(offs)


def _alpha_bw(scn, res):
    """Pointing error in beamwidths over time, (T, B)."""
    return pointing_error(res.theta, angles_to_direction(np.array(scn.source.theta))) / scn.power.beamwidth


def test_ku_1m2_off_the_beam_never_slews_away():
    """Issue 16: from 1–5 beamwidths off (no acquisition) the error never grows by more than a
    beamwidth; the starts whose power is above the floor (1, 1.5 θ3dB) converge."""
    scn = load_scenario('ku_1m2')
    radii = (1.0, 1.5, 2.0, 3.0, 5.0)
    res = simulate(scn, theta0=_off_beam_starts(scn, radii), duration=60.0, record_every=25)
    alpha = _alpha_bw(scn, res)
    assert_allclose(alpha[0], np.repeat(radii, 8), rtol=0.02)
    assert np.all(alpha <= alpha[0] + 1.0), (alpha.max(axis=0) - alpha[0]).max()
    assert np.all(alpha[-1, :16] < 0.1), alpha[-1, :16]


def test_without_the_fade_the_same_starts_slew_away():
    """What the test above guards against: the law at full drive on the floor's large h."""
    scn = load_scenario('ku_1m2', {'controller.fade_time': 0.0, 'controller.p_min': float('-inf')})
    res = simulate(scn, theta0=_off_beam_starts(scn, (1.5,)), duration=20.0, record_every=25)
    alpha = _alpha_bw(scn, res)
    assert np.any(alpha.max(axis=0) > alpha[0] + 1.0)


def test_dropout_keeps_or_regains_the_peak():
    scn = load_scenario('dropout')
    res = simulate(scn, duration=50.0, record_every=5)
    alpha, loss = _loss(scn, res)
    settled = res.t >= 15.0                                 # the start is 0.6 θ3dB off by design
    s = tracking_summary(res.t[settled], alpha[settled], loss[settled], scn.power.beamwidth)
    assert s['track_lost_at_s'] is None and s['max_loss_db'] < 0.3     # held through both dropouts
    during = (res.t >= 35.0) & (res.t < 40.0)
    assert np.all(res.power[during, 0] < -90.0)              # the dropout really was there


@pytest.mark.parametrize('text, words', [('nan', 'epsilon must be a finite number > 0, got nan'),
                                         ('-inf', 'epsilon must be a finite number > 0, got -inf'),
                                         ('abc', "epsilon must be a number, got 'abc'")])
def test_a_bad_override_is_named_in_words(text, words):
    """`--set controller.epsilon=nan` once surfaced numpy's "ufunc 'isfinite' not supported"."""
    from antenna_es.core.scenario import load_scenario
    from antenna_es.errors import ConfigError
    with pytest.raises(ConfigError, match=words):
        load_scenario('paper', {'controller.epsilon': text})
