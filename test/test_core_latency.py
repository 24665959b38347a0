"""Measurement delay and hold: the delayed averaged system of core.latency against the closed loop."""
import dataclasses
import functools
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from antenna_es.core import averaged as av
from antenna_es.core import latency as lat
from antenna_es.core.es_law import DITHERS
from antenna_es.core.loop import simulate
from antenna_es.core.plant import PlantParams
from antenna_es.core.power import cost
from antenna_es.core.receiver import ReceiverParams
from antenna_es.core.scenario import load_scenario
from antenna_es.study_latency import LatencySpec, rest_start_rates, scenario_for, settled

SCN = load_scenario('paper')
THETA_D = SCN.source.angles_at(0.0)
SPEC = LatencySpec()


def h(theta):
    return cost(SCN.power, theta, SCN.source.direction_at(0.0), SCN.es.p0)


# --- the theory's pieces ------------------------------------------------------
@pytest.mark.parametrize('model', ['paper', 'rigid'])
@pytest.mark.parametrize('corrected', [False, True])
def test_ideal_correlation_is_the_papers_averaging(model, corrected):
    plant = PlantParams(model, SCN.plant.inertia, SCN.plant.damping)
    theta = np.array([[1.1, 0.4], [0.3, 2.0]])
    ideal = av.DitherCorrelation.ideal(3 if model == 'paper' else 2)
    assert_allclose(av.averaged_force(plant, SCN.es, h, theta, corrected, ideal),
                    av.averaged_force(plant, SCN.es, h, theta, corrected), rtol=1e-12, atol=1e-15)


def test_undamped_plant_fast_law_and_ideal_receiver_give_the_ideal_correlation():
    plant = PlantParams('paper', SCN.plant.inertia, (0.0, 0.0))
    corr = lat.dither_correlation(plant, SCN.es, ReceiverParams(), 1e7, THETA_D)
    ideal = av.DitherCorrelation.ideal(3)
    assert_allclose(corr.gradient, ideal.gradient, atol=1e-4)
    assert_allclose(corr.velocity, ideal.velocity, atol=1e-4)


@pytest.mark.parametrize('latency', [0.004, 0.01, 0.03])
def test_a_pure_delay_rotates_the_sincos_gradient_force_by_d_over_epsilon(latency):
    rate = 500.0
    chain = lat._chain(SCN.es, ReceiverParams(latency_s=latency), rate)
    delta = (latency + 0.5 / rate) / SCN.es.epsilon                # receiver latency + half a torque hold
    gain = abs(chain[0])
    rotation = np.array([[np.cos(delta), -np.sin(delta)], [np.sin(delta), np.cos(delta)]])
    assert_allclose(lat.chain_correlation(SCN.es, chain), gain * rotation, atol=1e-9)
    assert lat.effective_delay(ReceiverParams(latency_s=latency), rate, SCN.es.epsilon) == \
        pytest.approx(latency + 0.5 / rate, abs=1e-12)


def test_receiver_response_is_the_hold_and_filter_of_the_closed_form():
    rate, n, tau = 500.0, 10, 0.004
    rx = ReceiverParams(rate_hz=rate / n, latency_s=0.006, time_constant_s=tau)
    omega = np.array([50.0, 100.0])
    x = omega / rate / 2
    hold = np.exp(-1j * omega * (n - 1) / rate / 2) * np.sin(n * x) / (n * np.sin(x))
    expected = np.exp(-1j * omega * 0.006) * hold / (1 + 1j * omega * tau)
    assert_allclose(lat.receiver_response(rx, rate, omega), expected, rtol=0.01)


def test_effective_delay_is_latency_hold_and_filter():
    rx = ReceiverParams(rate_hz=50.0, latency_s=0.01, time_constant_s=0.002)
    assert lat.effective_delay(rx, 500.0) == pytest.approx(rx.mean_delay(500.0), abs=2e-5)
    # at the dither frequency the filter's phase delay atan(Ωτ)/Ω < τ replaces τ
    assert lat.effective_delay(rx, 500.0, epsilon=0.01) == pytest.approx(0.01 + 0.01 + math.atan(0.2) / 100,
                                                                         abs=1e-4)
    # a jittered delay lands on the next sample: on average half a sample later than its mean
    jittery = ReceiverParams(latency_s=0.01, jitter_s=0.004)
    assert lat.effective_delay(jittery, 500.0) == pytest.approx(jittery.mean_delay(500.0) + 0.001, abs=2e-4)


def test_prediction_fields_and_margin_agree_with_stability():
    rows = [lat.predict(SCN.plant, SCN.es, SCN.power, ReceiverParams(latency_s=d), SCN.rate_hz, THETA_D)
            for d in (0.0, 0.008, 0.02, 0.06)]
    for p in rows:
        assert (p.margin > 1) == p.stable and p.samples_per_period == pytest.approx(2 * np.pi * 0.01 * 500)
        assert p.delay_over_epsilon == pytest.approx(p.delay_s / SCN.es.epsilon)
    assert [p.stable for p in rows] == [True, True, False, True]    # lost past ~13 ms, back at a dither period
    assert rows[0].delay_limit_s == pytest.approx(rows[1].delay_limit_s)
    assert rows[3].delay_limit_s > rows[3].delay_s > rows[2].delay_s > rows[0].delay_limit_s


def test_gaussian_db_pattern_of_ku_1m2_is_predicted_from_its_curvature():
    ku = load_scenario('ku_1m2')
    theta_s = ku.source.angles_at(0.0)
    fast = lat.predict(ku.plant, ku.es, ku.power, ReceiverParams(), ku.rate_hz, theta_s)
    late = lat.predict(ku.plant, ku.es, ku.power, ReceiverParams(latency_s=0.008), ku.rate_hz, theta_s)
    assert fast.stable and late.stable and late.decay_rate < fast.decay_rate
    assert np.linalg.norm(fast.steady_offset) < 0.01 * ku.power.beamwidth
    # ku_1m2's stiffness k1² h0 c/Iy ≈ 0.1 N·m/rad is ~8× the paper's: a shorter delay limit
    paper = lat.predict(SCN.plant, SCN.es, SCN.power, ReceiverParams(), SCN.rate_hz, THETA_D)
    assert fast.delay_s < fast.delay_limit_s < paper.delay_limit_s


# --- against the closed loop ----------------------------------------------------
def _scenario(eps=0.01, latency=0.0, rate=0.0, **es):
    scn = scenario_for(SPEC, eps, latency_s=latency, rate_hz=rate)
    return dataclasses.replace(scn, es=dataclasses.replace(scn.es, **es)) if es else scn


@functools.lru_cache(maxsize=None)
def _closed_loop(eps=0.01, latency=0.0, rate=0.0, duration=100.0, near=0.05, **es):
    """(converged per posture, steady θ − θd per posture) from θd ± (near, −near), averaged state at rest."""
    scn = _scenario(eps, latency, rate, **es)
    theta0 = THETA_D + near * np.array([[1.0, -1.0], [-1.0, 1.0]])
    with np.errstate(all='ignore'):
        res = simulate(scn, theta0, rest_start_rates(scn, theta0), duration=duration, record_every=5)
        return settled(res.t, res.error(), DITHERS[scn.es.dither].period * eps, duration)


@pytest.mark.parametrize('eps, latency, rate, rotated', [
    (0.01, 0.0, 0.0, False),       # the torque hold alone: half a sample
    (0.01, 0.006, 0.0, True),
    (0.02, 0.016, 0.0, True),
    (0.01, 0.062, 0.0, False),     # a dither period late (2πε = 63 ms): converges again, near the start
    (0.01, 0.0, 100.0, True),      # reports every 5th sample, held
])
def test_predicted_steady_offset_is_the_closed_loops_within_10_percent(eps, latency, rate, rotated):
    scn = _scenario(eps, latency, rate)
    pred = lat.predict(scn.plant, scn.es, scn.power, scn.receiver, scn.rate_hz, THETA_D)
    ok, offset = _closed_loop(eps, latency, rate)
    assert pred.stable and ok.all()
    measured = offset.mean(axis=0)
    assert np.linalg.norm(pred.steady_offset - measured) <= 0.1 * np.linalg.norm(measured)
    if rotated:                # ... where the undelayed averaged system is off by more than that
        undelayed = av.steady_offset(scn.plant, scn.es, h, THETA_D, corrected=True)
        assert np.linalg.norm(undelayed - measured) > 0.2 * np.linalg.norm(measured)


def _closed_loop_latency_limit(eps, predicted, rate_hz=500.0, **es):
    """Bisect the receiver latency on the sample grid between 0.5× and 1.5× ``predicted``: the
    (last converging, first not converging) latencies of the closed loop, s."""
    lo = math.floor(0.5 * predicted * rate_hz)
    hi = math.ceil(1.5 * predicted * rate_hz)
    assert _closed_loop(eps, lo / rate_hz, **es)[0].all(), 'no convergence at half the predicted limit'
    assert not _closed_loop(eps, hi / rate_hz, **es)[0].all(), 'still converges at 1.5× the predicted limit'
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if _closed_loop(eps, mid / rate_hz, **es)[0].all():
            lo = mid
        else:
            hi = mid
    return lo / rate_hz, hi / rate_hz


def _check_limit(eps, **es):
    scn = _scenario(eps, **es)
    pred = lat.predict(scn.plant, scn.es, scn.power, scn.receiver, scn.rate_hz, THETA_D)
    last_ok, first_bad = _closed_loop_latency_limit(eps, pred.latency_limit_s, **es)
    measured = 0.5 * (last_ok + first_bad)
    assert abs(pred.latency_limit_s - measured) <= 0.25 * measured, (pred.latency_limit_s, last_ok, first_bad)


def test_predicted_delay_limit_is_the_closed_loops_within_25_percent():
    _check_limit(0.01)


@pytest.mark.slow
@pytest.mark.parametrize('eps, gains', [(0.02, {}), (0.01, {'k1': 0.4, 'k2': 0.2})])
def test_predicted_delay_limit_within_25_percent_at_other_eps_and_gains(eps, gains):
    _check_limit(eps, **gains)
