"""bench.program_track: its baseline (direct SGP4, three calls per step) computes the product's target."""
import numpy as np
from numpy.testing import assert_allclose

from antenna_es import bench
from antenna_es.bench.program_track import DirectTrack
from antenna_es.core.program_track import controller_ephemeris
from antenna_es.studies import leo_tle_scenario


def test_program_track_bench_is_opt_in():
    bench.load_plugins()
    assert 'program_track' in bench.REGISTRY and 'program_track' not in bench.default_names()


def test_direct_baseline_gives_the_interpolated_target():
    eph = controller_ephemeris(leo_tle_scenario())
    direct = DirectTrack(controller_ephemeris(leo_tle_scenario()))
    for t in (3.3, 187.9, 361.05):
        fast, slow = eph.track(t), direct.track(t)
        assert_allclose(fast[0], slow[0], rtol=0, atol=1e-7)   # rad (the direct chain's GMST rounds to 2 cm)
        assert_allclose(fast[1], slow[1], rtol=0, atol=1e-6)            # rad/s: ±0.5 s differences' error
        assert_allclose(fast[2], slow[2], rtol=0, atol=1e-5)            # rad/s²
        assert np.all(np.abs(slow[1]) > 1e-4)                           # (a moving target)
