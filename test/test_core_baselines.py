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
