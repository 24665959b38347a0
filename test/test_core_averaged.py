"""Averaged systems: symmetric products, the missing C(ω)ω term, steady offsets."""
import dataclasses
import functools

import numpy as np
import pytest
from numpy.testing import assert_allclose

from antenna_es.core import averaged as av
from antenna_es.core.loop import simulate
from antenna_es.core.power import cost
from antenna_es.core.scenario import load_scenario

SCN = load_scenario('paper')
SRC = SCN.source.direction_at(0.0)
THETA_D = SCN.source.angles_at(0.0)


def h(theta):
    return cost(SCN.power, theta, SRC, SCN.es.p0)


@pytest.mark.parametrize('theta', [[0.3, -0.4], [1.9, 0.8], [-0.5, 2.6]])
def test_symmetric_products_by_finite_differences_equal_eqs_Y1_Y2(theta):
    theta = np.array(theta)
    closed = av.symmetric_products(SCN.plant, SCN.es, h, theta)
    for i in range(2):
        field = lambda th, i=i: av.input_fields(SCN.plant, SCN.es, h, th)[i]
        assert_allclose(av.symmetric_product_fd(field, theta), closed[i], rtol=1e-6, atol=1e-10)


def test_paper_averaged_force_is_minus_I_over_4_sum_of_symmetric_products():
    theta = np.array([1.1, 0.4])
    inertia = np.array(SCN.plant.inertia)
    sp = av.symmetric_products(SCN.plant, SCN.es, h, theta).sum(axis=0)
    assert_allclose(av.averaged_force(SCN.plant, SCN.es, h, theta, corrected=False), -inertia / 4 * sp,
                    rtol=1e-7, atol=1e-12)


def test_paper_averaged_system_predicts_no_offset_corrected_predicts_minus_0_04():
    paper = av.steady_offset(SCN.plant, SCN.es, h, THETA_D, corrected=False)
    corrected = av.steady_offset(SCN.plant, SCN.es, h, THETA_D, corrected=True)
    assert_allclose(paper, 0.0, atol=1e-9)
    assert -0.045 < corrected[0] < -0.037 and abs(corrected[1]) < 1e-9
    # the closed form of docs/averaging.md at the predicted point
    ix, iy, iz = SCN.plant.inertia
    th1 = THETA_D[0] + corrected[0]
    hv = h(THETA_D + corrected)
    formula = -(iy / 2) * (SCN.es.k2 / SCN.es.k1) ** 2 * (iz - ix) * hv * np.sin(2 * th1) / (ix * iz)
    assert_allclose(corrected[0], formula, rtol=1e-6)


@functools.lru_cache(maxsize=None)
def _closed_loop_offset(model='paper', k2=0.1, epsilon=0.01, rate_hz=500.0, duration=100.0, window=10.0):
    """Steady θ − θd of the closed loop from posture red (mean over the last ``window`` s)."""
    from antenna_es.core.plant import PlantParams
    scn = dataclasses.replace(SCN, rate_hz=rate_hz, physics_rate_hz=2 * rate_hz,
                              plant=PlantParams(model, SCN.plant.inertia, SCN.plant.damping),
                              es=dataclasses.replace(SCN.es, k2=k2, epsilon=epsilon))
    res = simulate(scn, scn.postures['red'], duration=duration, record_every=5)
    err = res.error()[:, 0, :]
    return scn, err[res.t >= duration - window].mean(axis=0)


@pytest.mark.parametrize('model, k2', [('paper', 0.1), ('paper', 0.14), ('rigid', 0.1)])
def test_corrected_averaged_system_predicts_the_closed_loop_offset_within_10_percent(model, k2):
    scn, measured = _closed_loop_offset(model, k2)
    predicted = av.steady_offset(scn.plant, scn.es, h, THETA_D, corrected=True)
    paper = av.steady_offset(scn.plant, scn.es, h, THETA_D, corrected=False)
    assert measured[0] < -0.02                                          # there is an offset ...
    assert abs(predicted[0] - measured[0]) <= 0.1 * abs(measured[0])    # ... the correction predicts it
    assert abs(paper[0]) < 1e-9                                         # ... eq. (averaged) predicts none


def test_offset_does_not_shrink_with_epsilon():
    _, base = _closed_loop_offset()
    _, half_eps = _closed_loop_offset(epsilon=0.005, rate_hz=1000.0)     # same samples per dither period
    assert abs(half_eps[0] - base[0]) < 0.05 * abs(base[0])


def test_offset_scales_like_k2_over_k1_squared():
    _, base = _closed_loop_offset(k2=0.1)
    _, larger = _closed_loop_offset(k2=0.14)
    assert larger[0] / base[0] == pytest.approx((0.14 / 0.1) ** 2, rel=0.05)


def test_averaged_trajectory_follows_the_closed_loop():
    from antenna_es.core.plant import initial_state
    """Converging trajectories: from a start 0.4 rad off, started in the averaging variables."""
    theta0 = THETA_D + np.array([0.3, -0.3])
    res = simulate(SCN, theta0, duration=40.0, record_every=25)
    closed = res.theta[:, 0, :]
    gaps = {}
    for corrected in (False, True):
        x0 = av.averaged_initial_state(SCN.plant, SCN.es, h, initial_state(SCN.plant, theta0))
        avg = av.simulate_averaged(SCN.plant, SCN.es, h, x0, duration=40.0, corrected=corrected, n_out=801)
        pred = np.stack([np.interp(res.t, avg.t, avg.theta[:, i]) for i in range(2)], axis=-1)
        gaps[corrected] = np.abs(closed - pred)
    assert np.max(gaps[True]) < 0.05                  # O(ε) averaging error on a 0.4 rad transient
    late = res.t >= 30.0
    assert np.max(gaps[True][late, 0]) < 0.3 * np.min(gaps[False][late, 0])   # the correction is what closes the gap
