"""Acquisition search (issue 16 item 2): patterns, detector, and the search mode on ku_1m2."""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

from antenna_es.core.acquisition import (
    Acquisition,
    AcquisitionDetector,
    SearchParams,
    SearchPattern,
    angles_to_plane,
    plane_to_angles,
)
from antenna_es.core.geometry import angle_between, boresight
from antenna_es.core.plant import PlantParams, gimbal_inertia
from antenna_es.core.power import pointing_error
from antenna_es.core.scenario import load_scenario
from antenna_es.core.simulator import PlantSimulation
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
    with pytest.raises(ConfigError, match=match):
        Acquisition(SearchParams(), BW, centre, soft_limits=soft)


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


# --------------------------------------------------------------------------
# detector
# --------------------------------------------------------------------------
RATE = 500.0


def _feed(det, powers, t0=0.0):
    """Feed powers at RATE; the angles of sample k are (k, −k) so a sample can be told from its angles."""
    for k, p in enumerate(powers):
        det.update(t0 + k / RATE, p, (float(k), -float(k)))


def _noise(n, level, seed=0):
    return level + 0.05 * np.random.default_rng(seed).standard_normal(n)


def test_floor_noise_and_single_spikes_never_acquire():
    p = _noise(5000, -100.0)
    p[::97] += 30.0                                    # single 30 dB spikes, 5 a second
    det = AcquisitionDetector(SearchParams(), floor_dbm=-100.0)
    _feed(det, p)
    assert not det.acquired and det.best_power < -99.5
    one_sample = AcquisitionDetector(SearchParams(despike=1), floor_dbm=-100.0)
    _feed(one_sample, p)
    assert one_sample.best_power > -75.0               # without the median a spike is the best sample


def test_acquired_after_the_dwell_and_a_single_dropout_does_not_restart_it():
    prm = SearchParams()
    p = np.concatenate([_noise(500, -100.0), _noise(500, -90.0, seed=1)])   # 10 dB up from sample 500
    times = []
    for despike in (5, 1):
        for dip in (False, True):
            q = p.copy()
            if dip:
                q[560] = -100.0                        # one sample back at the floor, mid-dwell
            det = AcquisitionDetector(SearchParams(despike=despike), floor_dbm=-100.0)
            _feed(det, q)
            assert det.acquired
            times.append(det.acquired_at)
    clean, dipped, raw_clean, raw_dipped = times
    t_up = 500 / RATE
    assert prm.dwell_s <= clean - t_up <= prm.dwell_s + 5 / RATE
    assert dipped == clean                              # the median hides the dip
    assert raw_dipped - raw_clean >= 0.1               # without it the dwell restarts after the dip


def test_best_is_where_the_peak_was_seen_not_where_detection_fired():
    k = np.arange(2000)
    p = -100.0 + 25.0 * np.exp(-((k - 1200) / 300.0) ** 2)      # a pass across the beam, peak at 1200
    p = 10 * np.log10(10 ** (p / 10) + 10 ** (-10)) + 0.05 * np.random.default_rng(3).standard_normal(k.size)
    det = AcquisitionDetector(SearchParams(), floor_dbm=-100.0)
    _feed(det, p)
    fired = round(det.acquired_at * RATE)
    assert fired < 1100                                 # fired well before the peak
    assert abs(det.best_angles[0] - 1200) <= 40         # the best sample's own angles
    assert det.best_angles[1] == -det.best_angles[0]
    assert det.best_power == pytest.approx(-75.0, abs=0.2)


def test_learned_floor_is_the_low_quantile_and_freezes_at_acquisition():
    prm = SearchParams()
    det = AcquisitionDetector(prm)
    _feed(det, _noise(400, -100.0))                     # 0.8 s: not yet learned
    assert det.floor is None and det.threshold is None
    _feed(det, _noise(600, -100.0, seed=2), t0=0.8)
    assert det.floor == pytest.approx(-100.0 - 1.28 * 0.05, abs=0.02)
    assert not det.acquired
    _feed(det, _noise(2000, -85.0, seed=4), t0=2.0)     # 15 dB up, then 4 s on the beacon
    assert det.acquired and det.acquired_at < 2.0 + prm.dwell_s + 0.02
    assert det.floor == pytest.approx(-100.06, abs=0.02)     # the beacon samples did not raise it


def test_a_search_that_starts_on_the_beacon_acquires_once_the_floor_is_learned():
    det = AcquisitionDetector(SearchParams())
    _feed(det, _noise(1000, -65.0))                     # 2 s on the beacon: the floor is unknown
    assert not det.acquired
    _feed(det, _noise(1500, -100.0, seed=5), t0=2.0)    # the pattern moves off it
    assert det.acquired and det.floor < -99.5
    assert det.best_angles[0] < 1000                    # the best point is where it started


def test_lost_after_the_timeout_below_the_threshold():
    prm = SearchParams(lost_timeout_s=2.0)
    det = AcquisitionDetector(prm, floor_dbm=-100.0)
    _feed(det, _noise(500, -80.0))
    assert det.acquired and det.present and not det.lost(1.0)
    _feed(det, _noise(750, -100.0, seed=6), t0=1.0)     # 1.5 s at the floor: not yet lost
    assert not det.present and not det.lost(2.5)
    _feed(det, _noise(500, -80.0, seed=7), t0=2.5)      # back
    _feed(det, _noise(1250, -100.0, seed=8), t0=3.5)    # 2.5 s at the floor
    assert det.lost(6.0) and not det.lost(5.0)


def test_samples_without_finite_power_or_angles_are_skipped():
    det = AcquisitionDetector(SearchParams(), floor_dbm=-100.0)
    for k in range(500):
        t = k / RATE
        det.update(t, math.nan if k % 2 else -80.0, (0.5, 0.5) if k % 3 else (math.nan, 0.5))
    assert det.acquired and np.all(np.isfinite(det.best_angles))


def test_detector_refuses_a_floor_that_is_not_a_power():
    with pytest.raises(ConfigError, match='floor'):
        AcquisitionDetector(SearchParams(), floor_dbm=math.nan)


# --------------------------------------------------------------------------
# the search mode on ku_1m2, headless, with a tracking torque of the test's own
# --------------------------------------------------------------------------
def _track(plant, target, theta, theta_dot, wn=15.0):
    """Computed-torque PD on the joint target (critically damped at ``wn`` rad/s)."""
    iy = plant.inertia[1]
    m2 = gimbal_inertia(plant, theta[0])
    a = target.theta_ddot + wn * wn * (target.theta - theta) + 2 * wn * (target.theta_dot - theta_dot)
    d1, d2 = plant.damping
    return iy * a[0] + d1 * target.theta_dot[0], m2 * a[1] + d2 * target.theta_dot[1]


def _acquire(scn, prm, start, floor, limit_s=80.0):
    sim = PlantSimulation(scn.plant, scn.power, scn.rate_hz, scn.physics_rate_hz, start, [0.0, 0.0], scn.seed)
    sim.set_source(scn.source.direction_at(0.0))
    acq = Acquisition(prm, scn.power.beamwidth, start, 0.0, floor)
    worst_lag, tau, prev, peak = 0.0, (0.0, 0.0), None, np.zeros(2)
    while acq.phase != 'done' and sim.t < limit_s:
        theta = np.array(sim.traj.positions())
        target = acq.update(sim.t, sim.measure(), theta)
        peak = np.maximum(peak, [np.abs(target.theta_dot).max(), np.abs(target.theta_ddot).max()])
        if prev is not None:                            # the reference moves as its own rate says
            worst_lag = max(worst_lag, float(np.abs(target.theta - prev.theta
                                                    - 0.5 * (target.theta_dot + prev.theta_dot) / scn.rate_hz).max()))
        prev = target
        tau = _track(scn.plant, target, theta, np.array(sim.traj.velocities()))
        sim.hold(*tau)
        sim.step()
    return acq, sim, tau, worst_lag, peak


@pytest.mark.parametrize('pattern, offset, direction, floor', [
    ('spiral', 3.0, 30.0, 'given'),
    ('spiral', 4.0, 150.0, 'learned'),
    ('spiral', 5.0, 270.0, 'given'),
    ('square', 3.5, 200.0, 'given'),
])
def test_search_finds_the_beacon_from_beamwidths_off(pattern, offset, direction, floor):
    scn = load_scenario('ku_1m2')
    bw = scn.power.beamwidth
    source = np.asarray(scn.source.theta)
    src_dir = scn.source.direction_at(0.0)
    psi = math.radians(direction)
    start = plane_to_angles(source, offset * bw * np.array([math.cos(psi), math.sin(psi)]))
    assert float(pointing_error(start, src_dir)) / bw == pytest.approx(offset, rel=1e-3)
    prm = SearchParams(pattern=pattern)
    acq, sim, tau, lag, peak = _acquire(scn, prm, start, scn.power.floor_dbm if floor == 'given' else None)
    assert acq.phase == 'done'
    # detection comes before the pattern has covered the disc that holds the beacon
    covers = next(t for t in np.append(np.arange(0.0, acq.pattern.t_end, 0.05), acq.pattern.t_end)
                  if acq.pattern.covered_radius(t) >= offset)
    assert acq.detected_at < covers
    assert acq.done_at < 60.0
    error = float(pointing_error(acq.best_angles, src_dir)) / bw
    assert error < 0.5
    assert float(pointing_error(np.array(sim.traj.positions()), src_dir)) / bw < 0.5
    # handed over at rest: the tracking torque is down to a small fraction of what the search took
    assert max(abs(tau[0]), abs(tau[1])) < 0.05 * max(prm.peak_torque(scn.plant))
    assert lag < 1e-3 * bw                              # no step in the reference anywhere
    assert peak[0] <= prm.max_rate * 1.01 and peak[1] <= prm.max_accel * 1.03    # braking and scans too
    print(f'{pattern} {offset} bw at {direction}°: detected {acq.detected_at:.1f} s, done {acq.done_at:.1f} s, '
          f'best {error:.3f} θ3dB, floor {acq.detector.floor:.2f} dBm')
