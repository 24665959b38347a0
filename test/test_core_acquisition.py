"""Acquisition search (issue 16 item 2): the search patterns."""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

from antenna_es.core.acquisition import (
    SearchParams,
    SearchPattern,
    angles_to_plane,
    plane_to_angles,
)
from antenna_es.core.geometry import angle_between, boresight
from antenna_es.core.plant import PlantParams
from antenna_es.errors import ConfigError

BW = math.radians(1.457)          # ku_1m2's θ3dB


def _disc_points(centre, radius, n, seed):
    """``n`` random joint angles within ``radius`` (rad on the sky) of ``centre``."""
    rng = np.random.default_rng(seed)
    r = radius * np.sqrt(rng.random(n))
    a = rng.random(n) * 2 * math.pi
    return plane_to_angles(centre, np.stack([r * np.cos(a), r * np.sin(a)], axis=-1))


def _gap(path, points):
    """Angle (rad) from each point to the nearest path sample."""
    chord, _ = cKDTree(boresight(path)).query(boresight(points))
    return 2 * np.arcsin(chord / 2)


# --------------------------------------------------------------------------
# parameters
# --------------------------------------------------------------------------
@pytest.mark.parametrize('kwargs, match', [
    (dict(pattern='circle'), r"search.pattern 'circle' is unknown; allowed: spiral, square"),
    (dict(extent=0.0), r'search.extent must be a finite number > 0 and <= 100 \(beamwidths\)'),
    (dict(step=2.5), r'search.step must be .*<= 2 \(beamwidths\)'),
    (dict(speed=math.nan), r'search.speed must be a finite number > 0 \(beamwidths/s\)'),
    (dict(max_rate=-1.0), r'search.max_rate .*\(rad/s\)'),
    (dict(max_accel=math.inf), r'search.max_accel .*\(rad/s²\)'),
    (dict(margin_db=0.0), r'search.margin_db must be a finite number > 0 \(dB\)'),
    (dict(dwell_s=-0.1), r'search.dwell_s must be a finite number >= 0 \(s\)'),
    (dict(lost_timeout_s=True), r'search.lost_timeout_s .*got True'),
    (dict(floor_quantile=0.7), r'search.floor_quantile must be .*<= 0.5'),
    (dict(despike=4), r'search.despike must be an odd whole number >= 1'),
    (dict(refine_extent='2'), r"search.refine_extent .*got '2'"),
])
def test_bad_search_params_are_refused_by_name(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        SearchParams(**kwargs)


def test_torque_check_against_the_saturation():
    prm = SearchParams()
    plant = PlantParams()
    need = prm.peak_torque(plant)
    assert need[0] >= plant.inertia[1] * prm.max_accel          # at least the tilt inertia's share
    prm.check_torque(plant, [need[0] / 0.7, need[1] / 0.7])      # within 75 %: fine
    with pytest.raises(ConfigError, match='joint 1'):
        prm.check_torque(plant, [need[0] / 0.8, 10.0])


def test_plane_map_round_trip_and_azimuth_scaling():
    centre = np.array([0.7, -3.0])
    xy = np.array([[0.01, 0.0], [0.0, -0.02], [0.03, 0.04]])
    theta = plane_to_angles(centre, xy)
    np.testing.assert_allclose(angles_to_plane(centre, theta), xy, atol=1e-12)
    # an azimuth offset x is about x / sin θ1 of θ2; the sky distance is |xy|
    assert theta[0, 1] - centre[1] == pytest.approx(0.01 / math.sin(0.7), rel=1e-3)
    np.testing.assert_allclose(angle_between(boresight(theta), boresight(centre)), np.hypot(*xy.T), rtol=1e-12)


# --------------------------------------------------------------------------
# patterns
# --------------------------------------------------------------------------
@settings(max_examples=12, deadline=None)
@given(pattern=st.sampled_from(['spiral', 'square']), extent=st.floats(1.0, 3.5), step=st.floats(0.4, 1.0),
       zenith=st.floats(0.35, 1.45), azimuth=st.floats(-math.pi, math.pi))
def test_every_point_of_the_disc_is_within_half_a_step_of_the_path(pattern, extent, step, zenith, azimuth):
    prm = SearchParams(pattern=pattern, extent=extent, step=step)
    sp = SearchPattern(prm, BW, [zenith, azimuth])
    points = _disc_points(sp.centre, extent * BW, 4000, seed=int(1e6 * zenith))
    gap = _gap(sp.path, points) / BW
    assert gap.max() <= 0.5 * step * 1.02 + 0.005
    assert gap.max() >= 0.3 * step                # the bound is tight: a coarser path would fail it


@pytest.mark.parametrize('pattern', ['spiral', 'square'])
@pytest.mark.parametrize('limits', [dict(), dict(max_rate=0.08, max_accel=0.1)], ids=['default', 'tight'])
def test_pattern_rates_and_accelerations_stay_within_the_limits(pattern, limits):
    prm = SearchParams(pattern=pattern, extent=2.5, **limits)
    sp = SearchPattern(prm, BW, [0.96, 2.8], t0=3.0)
    dt = 1e-3
    t = np.arange(sp.t0 - 0.1, sp.t_end + 0.1, dt)
    tg = [sp.target(x) for x in t]
    th = np.array([g.theta for g in tg])
    thd = np.array([g.theta_dot for g in tg])
    thdd = np.array([g.theta_ddot for g in tg])
    assert np.abs(thd).max() <= prm.max_rate * 1.01
    assert np.abs(thdd).max() <= prm.max_accel * 1.03
    sky = np.hypot(thd[:, 0], np.sin(th[:, 0]) * thd[:, 1])
    assert sky.max() <= prm.speed * BW * 1.01
    assert sky.max() >= 0.5 * min(prm.speed * BW, prm.max_rate)        # it does move at speed
    # the rates and accelerations are those of the angles (a reference a tracker can follow)
    np.testing.assert_allclose(np.gradient(th, dt, axis=0)[1:-1], thd[1:-1], atol=2e-3)
    assert np.percentile(np.abs(np.gradient(thd, dt, axis=0) - thdd), 99) <= 0.05 * prm.max_accel
    # at rest on the centre before it starts, at rest on its edge after it ends
    np.testing.assert_allclose(sp.target(0.0).theta, sp.centre)
    end = sp.target(sp.t_end + 5.0)
    assert np.all(end.theta_dot == 0.0)
    reach = float(angle_between(boresight(end.theta), boresight(sp.centre))) / BW
    assert reach >= prm.extent


@pytest.mark.parametrize('pattern', ['spiral', 'square'])
def test_covered_radius_is_covered_by_the_path_traced_so_far(pattern):
    prm = SearchParams(pattern=pattern, extent=3.0, step=0.6)
    sp = SearchPattern(prm, BW, [1.1, 0.3])
    times = np.linspace(0.0, sp.t_end, 7)[1:-1]
    radii = [sp.covered_radius(t) for t in times]
    assert radii == sorted(radii) and radii[-1] > 1.0
    for t, radius in zip(times, radii):
        traced = sp.path[:sp.segment.index_at(t - sp.t0) + 1]
        if radius > 0:
            gap = _gap(traced, _disc_points(sp.centre, radius * BW, 2000, seed=7)) / BW
            assert gap.max() <= 0.5 * prm.step * 1.02 + 0.005
        assert not sp.covered(t)
    assert sp.covered(sp.t_end) and sp.covered_radius(sp.t_end) >= prm.extent


@pytest.mark.parametrize('centre, soft, match', [
    ([0.12, 1.0], None, 'zenith'),
    ([math.pi - 0.12, 1.0], None, 'zenith or nadir'),
    ([0.96, 2.8], ([0.0, 2.75], [2.0, 3.0]), r'θ2 \(azimuth\) .* outside the soft limits'),
])
def test_pattern_refuses_the_zenith_and_the_soft_limits(centre, soft, match):
    with pytest.raises(ConfigError, match=match):
        SearchPattern(SearchParams(), BW, centre, soft_limits=soft)


@pytest.mark.parametrize('beamwidth, centre, match', [
    (0.0, [0.96, 2.8], r'beamwidth must be a finite angle in \(0, π/4\) rad'),
    (BW, [0.96, math.nan], r'search centre must be two finite joint angles'),
    (BW, 'north', r'search centre must be two finite joint angles'),
])
def test_pattern_refuses_a_bad_beamwidth_or_centre(beamwidth, centre, match):
    with pytest.raises(ConfigError, match=match):
        SearchPattern(SearchParams(), beamwidth, centre)


def test_pattern_refuses_a_speed_above_the_rate_limit():
    with pytest.raises(ConfigError, match='search.speed 3 beamwidths/s .* faster than search.max_rate'):
        SearchPattern(SearchParams(max_rate=0.05), BW, [0.96, 2.8])


def test_soft_limits_that_hold_the_whole_search_are_accepted():
    centre = np.array([0.96, 2.8])
    sp = SearchPattern(SearchParams(), BW, centre, soft_limits=(centre - 0.2, centre + 0.2))
    assert np.all(sp.path >= centre - 0.2) and np.all(sp.path <= centre + 0.2)
