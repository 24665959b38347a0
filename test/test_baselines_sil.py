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
    with pytest.raises(ConfigError, match="controller 'pid' is unknown; allowed: es, classical_es, step_track, cernml_es"):
        run_sil(RunConfig(scenario='paper', duration=1.0, out=tmp_path / 'b', controller='pid'), progress=None)
