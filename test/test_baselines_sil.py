"""Issue 7: each baseline converges in a short SIL run (`antenna-es run --controller NAME`)."""
import numpy as np
import pytest

from antenna_es.bag import BagReader
from antenna_es.sil import RunConfig, run_sil


@pytest.mark.parametrize('controller', ['classical_es', 'step_track'])
def test_baseline_converges_in_a_short_sil_run(controller, tmp_path):
    res = run_sil(RunConfig(scenario='paper', theta0=(1.1, 1.3), duration=30.0, out=tmp_path / 'bag',
                            controller=controller), progress=None)
    assert all(code == 0 for code in res.exit_codes.values()), res.exit_codes
    with BagReader(tmp_path / 'bag') as bag:
        assert bag.custom_data['controller'] == controller
        js = bag.read_series('/joint_states')
    err = js['position'] - np.array([np.pi / 4, np.pi / 2])
    late = js['stamp'] >= js['stamp'][-1] - 5.0                # the last 5 s of simulated time
    assert np.linalg.norm(err[0]) > 0.4                      # it had to move
    assert np.linalg.norm(err[late].mean(axis=0)) <= 0.05    # and settled on the source
    # lockstep closes the loop on the encoder reading of the sample it answers (the controller polls
    # and can see the power sample before its joint state: it waits for that one), so the run is
    # the headless loop's, not one delayed by a sample now and then
    from antenna_es.core.baselines import make_baseline
    from antenna_es.core.loop import simulate
    from antenna_es.core.scenario import load_scenario
    ref = simulate(load_scenario('paper'), np.array([1.1, 1.3]), duration=30.0,
                   controller=make_baseline(controller, 'paper', None))
    assert len(js['stamp']) == len(ref.t) and np.allclose(js['stamp'], ref.t, atol=1e-9)
    np.testing.assert_allclose(js['position'], ref.theta[:, 0], rtol=0, atol=1e-9)


def test_unknown_controller_is_rejected(tmp_path):
    from antenna_es.errors import ConfigError
    allowed = 'es, classical_es, step_track, cernml_es'
    with pytest.raises(ConfigError, match=f"controller 'pid' is unknown; allowed: {allowed}"):
        run_sil(RunConfig(scenario='paper', duration=1.0, out=tmp_path / 'b', controller='pid'), progress=None)


def test_cernml_es_moves_toward_the_source_in_a_short_sil_run(tmp_path):
    """baseline_controller with controller:=cernml_es (the library's steps on the setpoints, the PD
    loop on /joint_states): the lockstep run is the headless loop's, and it closes on the source."""
    from antenna_es.core.baselines import cernml_for_scenario, make_baseline
    from antenna_es.core.loop import simulate
    from antenna_es.core.scenario import load_scenario
    theta0, duration = np.array([1.1, 1.3]), 20.0
    res = run_sil(RunConfig(scenario='paper', theta0=tuple(theta0), duration=duration, out=tmp_path / 'bag',
                            controller='cernml_es'), progress=None)
    assert all(code == 0 for code in res.exit_codes.values()), res.exit_codes
    with BagReader(tmp_path / 'bag') as bag:
        assert bag.custom_data['controller'] == 'cernml_es'
        js = bag.read_series('/joint_states')
    err = np.linalg.norm(js['position'] - np.array([np.pi / 4, np.pi / 2]), axis=-1)
    late = js['stamp'] >= js['stamp'][-1] - 2.0
    assert err[0] > 0.4 and np.mean(err[late]) < 0.5 * err[0]     # it moved toward the source
    scn = load_scenario('paper')
    ref = simulate(scn, theta0, duration=duration,
                   controller=make_baseline('cernml_es', 'paper', None, cernml_for_scenario(scn)))
    assert len(js['stamp']) == len(ref.t) and np.allclose(js['stamp'], ref.t, atol=1e-9)
    np.testing.assert_allclose(js['position'], ref.theta[:, 0], rtol=0, atol=1e-9)


def test_cernml_parameters_override_the_patterns_tuning():
    from antenna_es.core.baselines import CERNML_TUNED, make_baseline
    from antenna_es.nodes.baseline_controller import BaselineController
    v = {'power_model': 'gaussian', 'beamwidth': 0.02, 'p0': -57.0,
         'cernml.gain': 0.0, 'cernml.amplitude': 0.003, 'cernml.cost_target': 3.0}
    fields = BaselineController._cernml(v)
    assert fields['gain'] == CERNML_TUNED['depoint'][0]       # 0: the pattern's tuning
    assert fields['amplitude'] == 0.003 and fields['cost_target'] == 3.0 and fields['p0'] == -57.0
    ctrl = make_baseline('cernml_es', 'gaussian', 0.02, fields)
    assert ctrl.seeker.adaptive_amplitude.cost_target == 3.0 and ctrl.seeker.oscillation_size == 0.003
