"""Baseline controllers (issue 7) converge on the paper scenario in the headless loop."""
import numpy as np
import pytest

from antenna_es.core.baselines import ClassicalES, ClassicalESParams, PDParams, StepTrack, StepTrackParams, pd_torque
from antenna_es.core.loop import simulate
from antenna_es.core.scenario import load_scenario
from antenna_es.errors import ConfigError


@pytest.mark.parametrize('make', [ClassicalES, StepTrack], ids=['classical_es', 'step_track'])
def test_baseline_converges_on_the_paper_scenario(make):
    scn = load_scenario('paper')
    ctrl = make()
    assert ctrl.needs_angles                       # unlike the symmetric-product law
    res = simulate(scn, scn.postures['red'], duration=80.0, record_every=25, controller=ctrl)
    err = res.error()[:, 0, :]
    late = res.t >= 70.0
    assert np.linalg.norm(err[late].mean(axis=0)) <= 0.05
    assert np.linalg.norm(err[0]) > 1.0            # it really had to move


def test_pd_inner_loop():
    pd = PDParams(kp=2.0, kd=0.5)
    np.testing.assert_allclose(pd_torque(pd, np.array([1.0, 0.0]), np.zeros(2), np.array([0.0, 2.0])), [2.0, -1.0])


@pytest.mark.parametrize('factory, kwargs, match', [
    (ClassicalESParams, dict(amplitude=0.0), 'amplitude'),
    (ClassicalESParams, dict(gain=np.nan), 'gain'),
    (StepTrackParams, dict(shrink=1.5), 'shrink'),
    (StepTrackParams, dict(dwell=-1.0), 'dwell'),
    (PDParams, dict(kp=0.0), 'kp'),
])
def test_bad_baseline_params(factory, kwargs, match):
    with pytest.raises(ConfigError, match=match):
        factory(**kwargs)


# --------------------------------------------------------------------------
# cernml_es: the cernml-extremum-seeking library in the baseline slot (issue 17, item 6)
# --------------------------------------------------------------------------
def _cernml(scenario: str):
    from antenna_es.core.baselines import cernml_for_scenario, make_baseline
    scn = load_scenario(scenario)
    return scn, make_baseline('cernml_es', scn.power.model, scn.power.beamwidth, cernml_for_scenario(scn))


def test_cernml_es_converges_on_the_paper_scenario():
    scn, ctrl = _cernml('paper')
    assert ctrl.needs_angles and ctrl.params.cost_target == pytest.approx(0.2)   # p0 − (p_ref − offset)
    res = simulate(scn, scn.postures['red'], duration=100.0, record_every=25, controller=ctrl)
    err = np.linalg.norm(res.error()[:, 0, :], axis=-1)
    assert err[0] > 1.0                                  # it had to move
    assert np.mean(err[res.t >= 90.0]) <= 0.05           # and settled on the source
    assert ctrl.amplitude[0] < 0.5                       # the adaptive amplitude shrank near the peak


def test_cernml_es_repeaks_after_each_depoint_step():
    from antenna_es.studies import compare_item
    row = compare_item('cernml_es', 'depoint')
    assert len(row['repeak_s']) == 4 and all(r is not None for r in row['repeak_s'])
    assert max(row['steady_rms_loss_db']) <= 0.1         # the acceptance target of the scenario


def test_cernml_es_steps_are_the_librarys():
    """The setpoints are the library's own steps (one per step_period, cost h = p0 − p), held in
    between and tracked by the PD loop."""
    from cernml.extremum_seeking import ExtremumSeeker

    from antenna_es.core.baselines import CernmlES, CernmlESParams
    prm = CernmlESParams(gain=3.0, amplitude=0.1, step_period=0.01, p0=1.0)
    ctrl = CernmlES(prm)
    ref = ExtremumSeeker(gain=3.0, oscillation_size=0.1, oscillation_sampling=prm.sampling)
    theta0, power = np.array([0.3, -0.2]), 0.7
    setpoints = []
    for k in range(200):                              # 500 Hz for 0.4 s: 40 library steps
        tau = ctrl.step(0.002 * k, np.array([power]), theta0[None, :], np.zeros((1, 2)))
        setpoints.append(theta0 + tau[0] / prm.pd.kp)
    held = np.unique(np.round(setpoints, 12), axis=0)
    step = ref.calc_next_step(theta0, cost=prm.p0 - power)
    expected = [theta0, step.params]
    for _ in range(38):
        step = ref.calc_next_step(step, cost=prm.p0 - power)
        expected.append(step.params)
    assert len(held) == 40                            # one new setpoint per step period
    got = np.array(setpoints)[::5]                    # the setpoint in force at each period's start
    np.testing.assert_allclose(got, np.array(expected)[:len(got)], atol=1e-12)
    assert np.ptp(got, axis=0).min() > 0.01           # and it dithers on both axes


def test_cernml_es_needs_the_library(monkeypatch):
    import sys

    from antenna_es.core.baselines import CernmlES
    monkeypatch.setitem(sys.modules, 'cernml.extremum_seeking', None)
    with pytest.raises(ConfigError, match='cernml-extremum-seeking'):
        CernmlES()


@pytest.mark.parametrize('kwargs, match', [
    (dict(gain=0.0), 'gain'), (dict(amplitude=-0.1), 'amplitude'), (dict(sampling=1), 'sampling'),
    (dict(amplitude_min=1.5), 'amplitude_min'), (dict(p0=np.inf), 'p0'), (dict(cost_target=-1.0), 'cost_target'),
])
def test_bad_cernml_params(kwargs, match):
    from antenna_es.core.baselines import CernmlESParams
    with pytest.raises(ConfigError, match=match):
        CernmlESParams(**kwargs)
