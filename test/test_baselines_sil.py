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
    late = js['t'] >= js['t'][-1] - 5.0
    assert np.linalg.norm(err[0]) > 0.4                      # it had to move
    assert np.linalg.norm(err[late].mean(axis=0)) <= 0.05    # and settled on the source


def test_unknown_controller_is_rejected(tmp_path):
    from antenna_es.errors import ConfigError
    with pytest.raises(ConfigError, match="controller 'pid' is unknown; allowed: es, classical_es, step_track"):
        run_sil(RunConfig(scenario='paper', duration=1.0, out=tmp_path / 'b', controller='pid'), progress=None)
