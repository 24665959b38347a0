"""core.timing.rate_stats: period statistics against streams built with known rate, jitter and holes."""
from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from antenna_es.analysis import metrics
from antenna_es.core.timing import TimingError, rate_stats
from antenna_es.errors import AntennaEsError


def test_regular_stream_has_its_rate_and_no_jitter():
    s = rate_stats(3.0 + np.arange(2001) / 250.0, nominal_rate_hz=250.0)
    assert_allclose(s['mean_rate_hz'], 250.0, rtol=1e-9)
    assert_allclose([s['period_mean'], s['nominal_period'], s['max_gap']], 0.004, rtol=1e-9)
    assert s['jitter_std'] < 1e-9 and s['period_p99_error'] < 1e-9 and s['period_mean_error'] < 1e-9
    assert (s['count'], s['gaps'], s['missing_estimate'], s['out_of_order']) == (2001, 0, 0, 0)
    assert_allclose(s['duration'], 8.0, rtol=1e-12)


def test_holes_count_the_samples_they_lack():
    t = np.arange(1000) / 100.0
    holes = np.delete(t, [100, 500, 501, 502])          # one hole of 1 sample, one of 3
    s = rate_stats(holes, nominal_rate_hz=100.0)
    assert s['gaps'] == 2 and s['missing_estimate'] == 4
    assert_allclose(s['max_gap'], 0.04, rtol=1e-9)
    # without a nominal rate the median period stands in for it
    assert rate_stats(holes)['missing_estimate'] == 4


def test_period_error_against_a_wrong_nominal_rate():
    s = rate_stats(np.arange(101) / 90.0, nominal_rate_hz=100.0)     # 90 Hz against a 100 Hz setpoint
    assert_allclose(s['period_mean_error'], 1 / 90 - 1 / 100, rtol=1e-9)
    assert_allclose(s['period_p99_error'], 1 / 90 - 1 / 100, rtol=1e-9)
    assert s['gaps'] == 0


def test_jitter_and_out_of_order():
    rng = np.random.default_rng(1)
    s = rate_stats(np.arange(20000) / 100.0 + rng.normal(0.0, 2e-4, 20000), nominal_rate_hz=100.0)
    assert_allclose(s['jitter_std'], np.sqrt(2) * 2e-4, rtol=0.05)     # difference of two jitters
    assert rate_stats([0.0, 0.02, 0.01, 0.03, 0.04])['out_of_order'] == 1


@pytest.mark.parametrize('times, kwargs, words', [
    ([0.0], {}, 'at least 2'),
    ([1.0, 1.0, 1.0], {}, 'span zero'),
    ([0.0, np.nan, 1.0], {}, 'non-finite'),
    ([[0.0, 1.0]], {}, '1-D'),
    ('abc', {}, 'array of numbers'),
    ([0.0, 1.0], {'nominal_rate_hz': 0.0}, 'nominal_rate_hz'),
    ([0.0, 1.0], {'gap_factor': -1.0}, 'gap_factor'),
])
def test_bad_input_names_the_argument(times, kwargs, words):
    with pytest.raises(TimingError, match=words) as info:
        rate_stats(times, **kwargs)
    assert isinstance(info.value, AntennaEsError) and isinstance(info.value, ValueError)
    # analysis users keep seeing AnalysisError with the same message
    with pytest.raises(metrics.AnalysisError, match=words):
        metrics.rate_stats(times, **kwargs)


def test_analysis_rate_stats_is_the_core_one():
    t = np.delete(np.arange(500) / 50.0, 7)
    assert metrics.rate_stats(t, 50.0) == rate_stats(t, 50.0)
