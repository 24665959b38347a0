"""Metrics against analytic cases (no ROS, no bags)."""
from __future__ import annotations

import json

import numpy as np
import pytest
from numpy.testing import assert_allclose

from antenna_es.analysis import metrics as m
from antenna_es.core.geometry import angles_to_direction
from antenna_es.errors import AntennaEsError


# --- convergence time ---------------------------------------------------------
def test_convergence_time_of_exponential_decay():
    t = np.linspace(0.0, 10.0, 10001)
    assert_allclose(m.convergence_time(t, np.exp(-t), tol=0.05), np.log(20.0), atol=1e-6)
    # a sign change does not matter: |err| is what settles
    assert_allclose(m.convergence_time(t, -2.0 * np.exp(-t / 2), tol=0.05), 2 * np.log(40.0), atol=1e-5)


def test_convergence_time_takes_the_last_entry_into_the_band():
    t = np.linspace(0.0, 10.0, 1001)
    e = np.where((t > 3) & (t < 4), 1.0, 0.0)           # inside, out for a while, inside again
    assert_allclose(m.convergence_time(t, e, tol=0.1), 4.0, atol=0.011)


def test_convergence_time_none_when_never_settling():
    t = np.linspace(0.0, 20.0, 2001)
    assert m.convergence_time(t, np.cos(t), tol=0.05) is None
    assert m.convergence_time(t, np.ones_like(t), tol=0.05) is None


def test_convergence_time_min_hold_and_always_inside():
    t = np.linspace(0.0, 10.0, 101)
    assert m.convergence_time(t, np.zeros_like(t)) == 0.0
    e = np.where(t < 9.5, 1.0, 0.0)
    assert m.convergence_time(t, e, tol=0.1, min_hold=1.0) is None
    assert m.convergence_time(t, e, tol=0.1, min_hold=0.2) is not None


# --- errors --------------------------------------------------------------------
def test_final_and_rms_error():
    t = np.linspace(0.0, 100.0, 100001)
    err = np.stack([-0.04 + 0.01 * np.sin(2 * np.pi * t), np.exp(-t)], axis=1)
    fe = m.final_error(t, err, window=10.0)
    assert fe.shape == (2,)
    assert_allclose(fe, [-0.04, 0.0], atol=1e-5)
    assert_allclose(m.rms_error(t, err[:, 0], window=10.0), np.sqrt(0.04 ** 2 + 0.01 ** 2 / 2), rtol=1e-4)
    assert isinstance(m.final_error(t, err[:, 0]), float)


def test_pointing_error_and_db_loss():
    src = angles_to_direction(np.array([np.pi / 4, np.pi / 2]))
    theta = np.array([[np.pi / 4, np.pi / 2], [np.pi / 4 + 0.1, np.pi / 2], [np.pi / 4, np.pi / 2 + 0.2]])
    alpha = m.pointing_error(theta, src)
    # along θ1 the angle is the θ1 error; along θ2 it shrinks by sinθ1 (small angles)
    assert_allclose(alpha[:2], [0.0, 0.1], atol=1e-12)
    assert_allclose(alpha[2], 2 * np.arcsin(np.sin(np.pi / 4) * np.sin(0.1)), atol=1e-12)
    bw = np.deg2rad(1.46)
    assert_allclose(m.pointing_loss_db(bw / 2, bw), 3.0)
    assert_allclose(m.pointing_loss_db(np.array([0.0, bw]), bw), [0.0, 12.0])


def test_fraction_within_is_time_weighted():
    t = np.array([0.0, 1.0, 4.0, 5.0])
    v = np.array([1.0, 0.0, 1.0, 0.0])                   # inside during [1, 4): 3 of 5 s
    assert_allclose(m.fraction_within(t, v, tol=0.5), 0.6)


def test_torque_stats_per_joint():
    t = np.linspace(0.0, 1.0, 100001)
    tau = np.stack([np.sin(2 * np.pi * 10 * t), -3.0 * np.ones_like(t)], axis=1)
    s = m.torque_stats(tau)
    assert_allclose(s['rms'], [1 / np.sqrt(2), 3.0], rtol=1e-4)
    assert_allclose(s['peak'], [1.0, 3.0], rtol=1e-6)


# --- timing --------------------------------------------------------------------
def test_rate_stats_of_a_regular_500_hz_stream():
    times = 12.0 + np.arange(5001) / 500.0
    s = m.rate_stats(times)
    assert_allclose(s['mean_rate_hz'], 500.0, rtol=1e-9)
    assert_allclose(s['period_mean'], 0.002, rtol=1e-9)
    assert s['jitter_std'] < 1e-9 and s['period_p99_error'] < 1e-9
    assert_allclose(s['max_gap'], 0.002, rtol=1e-6)
    assert s['gaps'] == 0 and s['missing_estimate'] == 0 and s['count'] == 5001


def test_rate_stats_reports_one_missing_sample():
    times = np.delete(np.arange(1000) / 500.0, 400)
    s = m.rate_stats(times, nominal_rate_hz=500.0)
    assert_allclose(s['max_gap'], 0.004, rtol=1e-6)
    assert s['gaps'] == 1 and s['missing_estimate'] == 1
    assert_allclose(s['mean_rate_hz'], 998 / 1.998, rtol=1e-9)


def test_rate_stats_jitter_and_out_of_order():
    rng = np.random.default_rng(0)
    times = np.arange(20000) / 100.0 + rng.normal(0.0, 1e-4, 20000)
    s = m.rate_stats(times, nominal_rate_hz=100.0)
    assert_allclose(s['jitter_std'], np.sqrt(2) * 1e-4, rtol=0.05)   # difference of two jitters
    swapped = np.array([0.0, 0.02, 0.01, 0.03])
    assert m.rate_stats(swapped)['out_of_order'] == 1


def test_topic_stats_counts_and_short_topics():
    out = m.topic_stats({'/a': np.arange(101) / 50.0, '/b': [1.0], '/c': []}, {'/a': 50.0})
    assert out['/a']['count'] == 101
    assert_allclose(out['/a']['mean_rate_hz'], 50.0)
    assert out['/b'] == {'count': 1, 'first': 1.0, 'last': 1.0, 'mean_rate_hz': None, 'max_gap': None,
                         'jitter_std': None, 'gaps': None, 'missing_estimate': None, 'out_of_order': None}
    assert out['/c']['count'] == 0 and out['/c']['first'] is None
    with pytest.raises(m.AnalysisError, match='/z'):
        m.topic_stats({'/a': [0.0, 1.0]}, {'/z': 10.0})


def test_latency_stats():
    sent = np.arange(1000) * 0.002
    lat = np.linspace(0.001, 0.002, 1000)
    s = m.latency_stats(sent, sent + lat)
    assert_allclose([s['p50'], s['p99'], s['min'], s['max']],
                    [np.percentile(lat, 50), np.percentile(lat, 99), 0.001, 0.002])
    with pytest.raises(m.AnalysisError, match='sent and received'):
        m.latency_stats(sent, sent[:-1])


# --- summary and table ---------------------------------------------------------
def _run(n=5001, duration=50.0):
    t = np.linspace(0.0, duration, n)
    src = np.array([np.pi / 4, np.pi / 2])
    err = np.stack([0.5 * np.exp(-t / 3), -0.4 * np.exp(-t / 2)], axis=1)
    tau = 0.1 * np.stack([np.cos(100 * t), np.sin(100 * t)], axis=1)
    power = 1.0 - (0.5 * np.sum(err ** 2, axis=1) + 0.2)
    return t, src + err, src, tau, power


def test_summarize_is_json_serializable_and_consistent():
    t, theta, src, tau, power = _run()
    s = m.summarize(t, theta, src, tau, power, unit='paper', beamwidth=0.1, name='red')
    text = json.dumps(s, allow_nan=False)
    assert json.loads(text) == s
    assert s['name'] == 'red' and s['power_unit'] == 'paper'
    assert_allclose(s['convergence_time_s'], m.convergence_time(t, np.linalg.norm(theta - src, axis=1), 0.05))
    assert_allclose(s['final_error_rad'], [0.0, 0.0], atol=1e-3)
    assert_allclose(s['power_final'], 0.8, atol=1e-5)
    assert_allclose(s['torque_peak_Nm'], [0.1, 0.1], rtol=1e-3)
    assert s['pointing_tol_rad'] == 0.05 and s['pointing_loss_final_db'] < 0.01
    assert all(type(v) in (float, int, str, list, type(None)) for v in s.values())


def test_summarize_without_power_or_beamwidth_and_moving_source():
    t, theta, src, tau, _ = _run()
    src_t = np.broadcast_to(src, theta.shape)
    s = m.summarize(t, theta, src_t, tau)
    assert s['power_final'] is None and s['pointing_loss_final_db'] is None
    assert s['pointing_tol_rad'] == s['tol_rad']


@pytest.mark.parametrize('arg, bad, match', [
    ('theta', np.zeros((10, 2)), 'theta must have one row per sample of t'),
    ('tau', np.zeros((5001, 3)), 'tau must have 2 components'),
    ('source_theta', np.zeros((7, 2)), 'source_theta must have one row'),
    ('power', np.zeros(3), 'power must have one row'),
    ('t', np.linspace(1, 0, 5001), 't must be non-decreasing'),
])
def test_summarize_rejects_mismatched_input(arg, bad, match):
    t, theta, src, tau, power = _run()
    kwargs = dict(t=t, theta=theta, source_theta=src, tau=tau, power=power)
    kwargs[arg] = bad
    with pytest.raises(m.AnalysisError, match=match) as info:
        m.summarize(**kwargs)
    assert isinstance(info.value, ValueError) and isinstance(info.value, AntennaEsError)


def test_nan_is_rejected_with_the_argument_name():
    t, theta, src, tau, power = _run()
    tau = tau.copy()
    tau[3, 1] = np.nan
    with pytest.raises(m.AnalysisError, match='tau has 1 non-finite'):
        m.summarize(t, theta, src, tau, power)


def test_summarize_result_on_a_short_simulation():
    from antenna_es.core.loop import simulate
    from antenna_es.core.scenario import load_scenario
    scn = load_scenario('paper')
    res = simulate(scn, np.array([scn.posture('red'), scn.posture('blue')]), duration=1.0, record_every=5)
    rows = m.summarize_result(res, names=['red', 'blue'], window=0.5)
    assert [r['name'] for r in rows] == ['red', 'blue']
    assert rows[0]['samples'] == res.t.size
    with pytest.raises(m.AnalysisError, match='names has 1 entries for 2'):
        m.summarize_result(res, names=['red'])


def test_format_table():
    rows = [{'name': 'red', 't': 12.3456, 'tau': [0.1, 0.25], 'n': 3},
            {'name': 'yellow', 't': None, 'tau': [1.0, 2.0], 'n': 10}]
    text = m.format_table(rows, ['name', ('t', 't (s)', '{:.2f}'), ('tau', 'τ rms (N·m)'), 'n', 'missing'])
    lines = text.splitlines()
    assert len(lines) == 4
    assert lines[0].split() == ['name', 't', '(s)', 'τ', 'rms', '(N·m)', 'n', 'missing']
    assert '12.35' in lines[2] and '0.1 / 0.25' in lines[2]
    assert lines[3].startswith('yellow') and ' - ' in lines[3] + ' '
    assert len({len(line) for line in lines[:2]}) == 1        # header and rule line up
    with pytest.raises(m.AnalysisError, match='columns'):
        m.format_table(rows, [])


def test_summarize_reports_time_within_tenth_and_half_beamwidth():
    import numpy as np

    from antenna_es.analysis.metrics import summarize
    t = np.linspace(0.0, 10.0, 1001)
    bw = 0.02
    src = np.array([0.8, 1.0])
    # pointing error sweeps 0 → 0.6 θ3dB along θ1: within θ3dB/10 for 1/6 of the time, θ3dB/2 for 5/6
    theta = np.stack([src[0] + 0.6 * bw * t / 10.0, np.full_like(t, src[1])], axis=-1)
    out = summarize(t, theta, src, np.zeros((t.size, 2)), unit='dBm', beamwidth=bw)
    assert abs(out['time_within_bw_over_10'] - 1 / 6) < 0.01
    assert abs(out['time_within_bw_over_2'] - 5 / 6) < 0.01
    assert out['pointing_loss_rms_db'] > 0
    paper = summarize(t, theta, src, np.zeros((t.size, 2)))
    assert 'time_within_bw_over_10' not in paper               # no beamwidth in paper units


# --- without a source: power, loss below the peak, torques -----------------------
def test_power_loss_against_the_observed_and_a_given_peak():
    t = np.linspace(0.0, 20.0, 2001)
    power = -60.0 - 4.0 * np.exp(-t / 2.0) * (1 + np.cos(3 * t)) / 2     # dBm, up to 4 dB below -60
    obs = m.power_loss_stats(t, power, window=5.0)
    assert obs['power_peak'] == power.max() and obs['power_peak_from'] == 'observed maximum'
    loss = power.max() - power
    last = t >= t[-1] - 5.0
    assert_allclose([obs['power_loss_final_db'], obs['power_loss_mean_db'], obs['power_loss_max_db']],
                    [loss[last].mean(), loss.mean(), loss.max()])
    assert obs['power_loss_min_db'] == 0.0
    # the loss only falls below 3 dB (1 dB) once the envelope 4 e^(-t/2) is below it, at least
    dt = np.diff(t)
    assert_allclose(obs['time_within_3db_of_peak'], np.sum(dt * (loss[:-1] <= 3.0)) / 20.0)
    assert obs['time_within_1db_of_peak'] < obs['time_within_3db_of_peak'] < 1.0
    given = m.power_loss_stats(t, power, peak=-59.5, window=5.0)
    assert given['power_peak_from'] == 'given'
    assert_allclose(given['power_loss_final_db'], -59.5 - power[last].mean())
    with pytest.raises(m.AnalysisError, match='peak must be finite'):
        m.power_loss_stats(t, power, peak=float('nan'))


def test_summarize_without_a_source_leaves_the_pointing_keys_none():
    t = np.linspace(0.0, 4.0, 401)
    theta = np.stack([0.3 + 0.1 * t, 0.5 - 0.05 * t], axis=-1)
    tau = np.stack([np.sin(t), 0.5 * np.cos(t)], axis=-1)
    power = -70.0 + np.sin(t)
    out = m.summarize(t, theta, None, tau, power, unit='dBm', beamwidth=0.1, window=1.0)
    assert all(out[k] is None for k in m.SOURCE_KEYS)
    assert_allclose(out['torque_rms_Nm'], np.sqrt(np.mean(tau ** 2, axis=0)))
    assert (out['power_max'], out['power_min']) == (power.max(), power.min())
    assert_allclose(out['power_loss_max_db'], power.max() - power.min())
    with_src = m.summarize(t, theta, [0.5, 0.4], tau, power, unit='dBm', beamwidth=0.1, window=1.0)
    assert all(with_src[k] is not None for k in m.SOURCE_KEYS if not k.endswith('convergence_time_s'))
    # what needs no source is the same with or without one
    for key in ('torque_rms_Nm', 'torque_peak_Nm', 'power_final', *m.POWER_LOSS_KEYS):
        assert out[key] == with_src[key], key
    paper = m.summarize(t, theta, None, tau, power)
    assert all(paper[k] is None for k in m.POWER_LOSS_KEYS)        # paper units: no loss in dB
