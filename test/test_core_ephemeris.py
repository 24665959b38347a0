"""core.ephemeris: TLE files, SGP4 positions, the site and the joint target of program track."""
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from antenna_es.core.ephemeris import Ephemeris, Site, load_tle, parse_tle, teme_to_ecef
from antenna_es.core.scenario import config_dir, load_scenario
from antenna_es.core.source import SourceParams
from antenna_es.errors import ConfigError

# The ISS set of the sgp4 package's documentation (also config/tle/iss_2019-12-09.tle)
L1 = '1 25544U 98067A   19343.69339541  .00001764  00000-0  38792-4 0  9991'
L2 = '2 25544  51.6439 211.2001 0007417  17.6667  85.6398 15.50103472202482'
SHIPPED = 'tle/iss_2019-12-09.tle'
#: the pass of scenario leo_tle: Villanova University, PA, from 10° elevation on
PASS = dict(motion='tle', tle_file=SHIPPED, site=(40.0375, -75.3420, 130.0), start_utc='2019-12-10T22:03:30Z')


def _write(tmp_path, text):
    path = tmp_path / 'sats.tle'
    path.write_text(text)
    return path


def test_two_and_three_line_sets_with_comments(tmp_path):
    sets = parse_tle(f'# a comment\n\nISS (ZARYA)\n{L1}\n{L2}\n0 AGAIN\n{L1}\n{L2}\n{L1}\n{L2}\n')
    assert [s.name for s in sets] == ['ISS (ZARYA)', 'AGAIN', '']
    assert all(s.catalog_number == '25544' for s in sets)
    path = _write(tmp_path, f'ISS (ZARYA)\n{L1}\n{L2}\n')
    assert load_tle(path, 'iss (zarya)').line2 == L2
    assert load_tle(path, '25544').name == 'ISS (ZARYA)'
    with pytest.raises(ConfigError, match=r"satellite 'NOAA 19' is not in TLE file .*ISS \(ZARYA\) \(25544\)"):
        load_tle(path, 'NOAA 19')


@pytest.mark.parametrize('text, line, what', [
    (f'ISS\n{L1[:-1]}8\n{L2}\n', 2, 'checksum'),                 # last digit of line 1 changed
    (f'{L1}\n{L2[:30]}9{L2[31:]}\n', 2, 'checksum'),              # a digit of line 2 changed
    (f'ISS\n{L1}\n', 2, 'not followed by line 2'),
    (f'{L2}\n', 1, 'line 2 without a line 1'),
    (f'ISS\n{L1}\nISS\n', 3, 'expected TLE line 2'),
    (f'{L1}\n2 25545{L2[7:-1]}' + '3\n', 2, 'catalog numbers'),
    (f'{L1[:30]}\n{L2}\n', 1, '69 characters'),
])
def test_bad_sets_name_the_file_and_line(tmp_path, text, line, what):
    path = _write(tmp_path, text)
    with pytest.raises(ConfigError, match=rf'{path}:{line}: .*{what}'):
        load_tle(path)


def test_missing_and_empty_files(tmp_path):
    with pytest.raises(ConfigError, match='nope.tle does not exist'):
        load_tle(tmp_path / 'nope.tle')
    with pytest.raises(ConfigError, match='holds no TLE set'):
        load_tle(_write(tmp_path, '# nothing\n'))


def test_sgp4_documented_iss_position():
    # sgp4 docs: jd, fr = 2458827, 0.362605 gives TEME r = (-6102.44..., -986.33..., -2820.31...) km
    err, r, v = load_tle(SHIPPED).satrec().sgp4(2458827, 0.362605)
    assert err == 0
    assert_allclose(r, (-6102.44, -986.33, -2820.31), atol=0.01)
    assert_allclose(v, (-1.45, -5.52, 5.10), atol=0.01)
    assert load_tle(SHIPPED).epoch_utc.isoformat().startswith('2019-12-09T16:38:29')


def test_teme_to_earth_fixed_turns_by_gmst():
    # GMST at J2000.0 (JD 2451545.0 UT1) is 280.46061837° (Meeus, Astronomical Algorithms, eq. 12.4 at T = 0),
    # so the TEME x axis (the equinox) is at longitude -280.46061837°
    x, y, z = teme_to_ecef((7000.0, 0.0, 10.0), 2451545.0)
    assert math.isclose(math.hypot(x, y), 7000.0) and z == 10.0
    assert math.isclose(math.degrees(math.atan2(y, x)) % 360.0, 360.0 - 280.46061837, abs_tol=1e-6)


@pytest.mark.parametrize('lat, lon', [(0.0, 0.0), (40.0375, -75.342), (-33.9, 151.2)])
def test_site_axes_up_north_east(lat, lon):
    site = Site(lat, lon, 130.0)
    axes = site.base_axes()
    assert_allclose(axes @ axes.T, np.eye(3), atol=1e-12)
    assert_allclose(np.cross(axes[0], axes[1]), axes[2], atol=1e-12)      # right-handed, K up
    r = site.ecef_km()
    east, north, up = axes
    for offset, expected in ((up, (0.0, None)), (north, (90.0, 90.0)), (east, (90.0, 0.0))):
        th1, th2 = np.degrees(_angles(site.to_base(r + 100.0 * offset)))
        assert math.isclose(th1, expected[0], abs_tol=1e-9)
        if expected[1] is not None:
            assert math.isclose(th2, expected[1], abs_tol=1e-9)
    # with I north (i_azimuth_deg 0), north is θ2 = 0 and east θ2 = −90° (J points west)
    turned = Site(lat, lon, 130.0, i_azimuth_deg=0.0)
    assert math.isclose(np.degrees(_angles(turned.to_base(r + 100.0 * north)))[1], 0.0, abs_tol=1e-9)
    assert math.isclose(np.degrees(_angles(turned.to_base(r + 100.0 * east)))[1], -90.0, abs_tol=1e-9)


def test_site_on_the_equator_is_on_the_x_axis():
    assert_allclose(Site(0.0, 0.0, 0.0).ecef_km(), (6378.137, 0.0, 0.0))
    assert_allclose(Site(90.0, 0.0, 0.0).ecef_km(), (0.0, 0.0, 6356.752314245), atol=1e-6)   # WGS-84 b


def _angles(v):
    from antenna_es.core.geometry import direction_to_angles
    return direction_to_angles(np.asarray(v))


def _geodetic(r):
    """Geodetic latitude, longitude (deg) of an ECEF point (fixed-point iteration, not the library's map)."""
    a, f = 6378.137, 1 / 298.257223563
    e2 = f * (2 - f)
    p = math.hypot(r[0], r[1])
    lat = math.atan2(r[2], p)
    for _ in range(50):
        n = a / math.sqrt(1 - e2 * math.sin(lat) ** 2)
        h = p / math.cos(lat) - n
        lat = math.atan2(r[2], p * (1 - e2 * n / (n + h)))
    return math.degrees(lat), math.degrees(math.atan2(r[1], r[0]))


def test_satellite_over_the_site_is_at_the_zenith_and_north_of_a_site_south_of_it():
    tle = load_tle(SHIPPED)
    probe = Ephemeris(tle, Site(0.0, 0.0), '2019-12-10T22:00:00Z')
    t = 123.4
    lat, lon = _geodetic(probe.ecef_km(t))
    above = Ephemeris(tle, Site(lat, lon, 0.0), '2019-12-10T22:00:00Z')
    assert above.angles(t)[0] < 3e-8     # θ1 = 0: straight up (arccos of 1 − 1 ulp is 1.5e-8)
    south = Ephemeris(tle, Site(lat - 5.0, lon, 0.0), '2019-12-10T22:00:00Z')
    th1, th2 = south.angles(t)
    assert 0.1 < th1 < np.pi / 2 and math.isclose(th2, np.pi / 2, abs_tol=1e-8)   # due north: +J in ENU
    north_i = Ephemeris(tle, Site(lat - 5.0, lon, 0.0, i_azimuth_deg=0.0), '2019-12-10T22:00:00Z')
    assert math.isclose(north_i.angles(t)[1], 0.0, abs_tol=1e-8)


def test_track_rates_match_the_angles_and_azimuth_is_continuous():
    eph = SourceParams(**PASS).ephemeris
    ts = np.arange(0.0, 375.0, 1.0)
    tracked = np.array([eph.track(t)[0] for t in ts])
    assert np.all(np.abs(np.diff(tracked[:, 1])) < 0.1)             # no 2π jumps
    wrapped = eph.angles(ts)
    assert_allclose(np.cos(tracked[:, 1] - wrapped[:, 1]), 1.0, atol=1e-12)
    for t in (30.0, 190.0, 320.0):
        th, rate, acc = eph.track(t)
        d = 1e-2
        plus, minus = eph.track(t + d)[0], eph.track(t - d)[0]
        assert_allclose(rate, (plus - minus) / (2 * d), rtol=1e-3, atol=1e-7)
        rp, rm = eph.track(t + d)[1], eph.track(t - d)[1]
        assert_allclose(acc, (rp - rm) / (2 * d), rtol=5e-2, atol=1e-7)
    th, _, _ = eph.track(10.0, near=th[1] + 4 * np.pi)                 # another turn on request
    assert math.isclose(th[1] - eph.angles(10.0)[1], 4 * np.pi, abs_tol=1e-9)


def test_aged_satellite_runs_behind_along_its_track():
    eph = SourceParams(**PASS).ephemeris
    old = eph.aged(1.0)
    assert old.along_track_s == 1.0 and eph.along_track_s == 0.0
    t = 150.0
    now = np.array(eph.ecef_km(t))
    velocity = (np.array(eph.ecef_km(t + 0.5)) - np.array(eph.ecef_km(t - 0.5)))
    gap = now - np.array(old.ecef_km(t))
    assert 6.5 < np.linalg.norm(gap) < 8.0                           # ~7.2 km/s over the ground, 1 s
    assert gap @ velocity / (np.linalg.norm(gap) * np.linalg.norm(velocity)) > 0.999


def test_shipped_scenario_pass_is_high_but_not_overhead():
    scn = load_scenario('leo_tle')
    eph = scn.source.ephemeris
    assert (config_dir() / SHIPPED).is_file() and 0.0 < eph.age_days < 3.0
    passes = eph.passes(-300.0, scn.duration + 300.0, step=5.0, min_elevation=np.radians(10.0))
    assert len(passes) == 1
    p = passes[0]
    assert np.radians(30) < p['max_elevation'] < np.radians(70)
    assert p['rise'] <= 0.0 and p['set'] >= scn.duration - 5.0
    assert scn.source.motion == 'tle' and scn.program.along_track_s > 0
    from antenna_es.core.program_track import controller_ephemeris
    assert_allclose(scn.initial_position, controller_ephemeris(scn).track(0.0)[0], atol=1e-3)   # as its comment says


def test_tle_source_motion_and_its_errors(tmp_path):
    src = SourceParams(motion='tle', tle_file=SHIPPED, site=(40.0, -75.0, 0.0), start_utc='2019-12-10T22:03:30Z')
    d = src.direction_at(12.0)
    assert math.isclose(np.linalg.norm(d), 1.0)
    assert_allclose(src.angles_at(12.0), src.ephemeris.angles(12.0))
    assert not src.is_static
    with pytest.raises(ConfigError, match='source motion tle needs source.site, source.start_utc'):
        SourceParams(motion='tle', tle_file=SHIPPED)
    with pytest.raises(ConfigError, match="start_utc 'yesterday' is not an ISO 8601 time"):
        SourceParams(motion='tle', tle_file=SHIPPED, site=(40.0, -75.0, 0.0), start_utc='yesterday')
    with pytest.raises(ConfigError, match='site latitude must be in'):
        SourceParams(motion='tle', tle_file=SHIPPED, site=(140.0, -75.0, 0.0), start_utc='2019-12-10T22:00:00Z')
    bad = _write(tmp_path, f'{L1[:-1]}0\n{L2}\n')
    with pytest.raises(ConfigError, match=rf'{bad}:1: TLE line 1 checksum'):
        load_scenario('leo_tle', {'source.tle_file': str(bad)})


def test_interpolated_track_keeps_its_error_bound_against_direct_sgp4():
    """The per-step path (Hermite segments between SGP4 nodes) against the direct chain at off-node times."""
    from antenna_es.core.ephemeris import NODE_STEP_S
    from antenna_es.core.geometry import angle_between
    eph = SourceParams(**PASS).ephemeris.aged(2.0)
    bound = eph.interpolation_bound()
    ts = np.random.default_rng(3).uniform(-50.0, 425.0, 400)
    ts = ts[np.abs(ts / NODE_STEP_S - np.round(ts / NODE_STEP_S)) > 0.05]      # off the nodes
    exact = eph.exact_topocentric_km(ts)
    fast = np.array([eph.topocentric_km(t) for t in ts])                       # per step, as a controller asks
    err_km = np.linalg.norm(fast - exact, axis=-1)
    assert err_km.max() <= bound['position_km']
    # the bound's M4 against the fourth difference of the direct chain (1 s steps) over the pass
    grid = eph.exact_topocentric_km(np.arange(-60.0, 440.0, 1.0))
    m4 = np.abs(np.diff(grid, n=4, axis=0)).max()
    assert m4 < bound['m4_km_s4'] < 20 * m4
    angle = angle_between(fast / np.linalg.norm(fast, axis=-1, keepdims=True),
                          exact / np.linalg.norm(exact, axis=-1, keepdims=True))
    assert angle.max() <= bound['angle_rad'] < 1e-6 * 0.0254                  # a millionth of θ3dB (1.2 m Ku)
    # θ̇, θ̈: against central differences of the direct chain's angles (0.01 s for θ̇, 0.1 s for θ̈: each
    # difference's own error, truncation and rounding, is below 1e-9 rad/s, 1e-8 rad/s²)
    for t in ts[:20]:
        th, rate, acc = eph.track(t)
        a = {d: _angles(eph.exact_topocentric_km(t + d * np.array([-1.0, 0.0, 1.0]))) for d in (0.01, 0.1)}
        for d in a:
            a[d][:, 1] = np.unwrap(a[d][:, 1])
        assert_allclose(np.cos(th[1] - a[0.1][1, 1]), 1.0, atol=1e-14)
        assert_allclose(th[0], a[0.1][1, 0], atol=bound['angle_rad'])
        assert_allclose(rate, (a[0.01][2] - a[0.01][0]) / 0.02, rtol=0, atol=bound['rate_rad_s'] + 1e-9)
        assert_allclose(acc, (a[0.1][2] - 2 * a[0.1][1] + a[0.1][0]) / 0.01, rtol=0,
                        atol=bound['acc_rad_s2'] + 1e-8)
