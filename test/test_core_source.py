"""Source motion, beacon effects, dish beamwidth, receiver chain."""
import numpy as np
import pytest
from numpy.testing import assert_allclose

from antenna_es.core import power as pw
from antenna_es.core.beacon import Beacon, BeaconParams
from antenna_es.core.geometry import angles_to_direction, direction_to_angles
from antenna_es.core.source import SourceParams, load_waypoints
from antenna_es.errors import ConfigError


def test_static_source_by_angles_or_vector():
    a = SourceParams(theta=(0.7, -1.2))
    b = SourceParams(direction=tuple(3.0 * angles_to_direction(np.array([0.7, -1.2]))))
    assert_allclose(a.direction_at(5.0), b.direction_at(0.0), atol=1e-15)
    assert a.is_static and b.is_static


def test_drift_and_step_depoint():
    d = SourceParams(motion='drift', theta=(0.5, 0.1), drift_rate=(0.01, -0.02))
    assert_allclose(d.angles_at(10.0), [0.6, -0.1], atol=1e-12)
    s = SourceParams(motion='step', theta=(0.5, 0.1), steps=[[1.0, 0.01, 0.0], [2.0, 0.0, 0.02]])
    assert_allclose(s.angles_at(0.5), [0.5, 0.1], atol=1e-12)
    assert_allclose(s.angles_at(1.5), [0.51, 0.1], atol=1e-12)
    assert_allclose(s.angles_at(2.5), [0.51, 0.12], atol=1e-12)
    assert not s.is_static


def test_leo_pass_is_a_great_circle_through_the_peak_elevation():
    p = SourceParams(motion='leo_pass', peak_elevation=np.deg2rad(80), pass_azimuth=0.3, pass_duration=600.0)
    ts = np.linspace(0, 600, 601)
    dirs = np.stack([p.direction_at(t) for t in ts])
    assert_allclose(np.linalg.norm(dirs, axis=1), 1.0, atol=1e-12)
    # all on one great circle: a common normal
    normal = np.cross(dirs[100], dirs[400])
    normal /= np.linalg.norm(normal)
    assert np.max(np.abs(dirs @ normal)) < 1e-12
    elevation = np.pi / 2 - direction_to_angles(dirs)[:, 0]
    assert_allclose(elevation.max(), np.deg2rad(80), atol=1e-9)
    assert_allclose(direction_to_angles(p.direction_at(300.0))[1], 0.3, atol=1e-12)     # azimuth at the peak
    assert_allclose(elevation[[0, -1]], 0.0, atol=1e-9)                                 # horizon to horizon
    # uniform angular rate π / duration
    step = np.arccos(np.clip(np.sum(dirs[1:] * dirs[:-1], axis=1), -1, 1))
    assert_allclose(step, np.pi / 600.0, rtol=1e-6)


def test_high_pass_azimuth_rate_near_zenith():
    """At closest approach the azimuth rate is ω / sin(z_min): 5.8x ω at 80°, 57x at 89°."""
    for peak_deg in (60.0, 80.0, 89.0):
        p = SourceParams(motion='leo_pass', peak_elevation=np.deg2rad(peak_deg), pass_duration=600.0)
        omega = np.pi / 600.0
        h = 1e-3
        az = [direction_to_angles(p.direction_at(300.0 + dt))[1] for dt in (-h, h)]
        rate = (az[1] - az[0]) / (2 * h)
        assert_allclose(abs(rate), omega / np.sin(np.deg2rad(90 - peak_deg)), rtol=1e-5)


def test_waypoints_inline_csv_and_yaml(tmp_path):
    rows = [[0.0, 0.5, 0.0], [10.0, 0.5, 0.2], [20.0, 0.7, 0.2]]
    w = SourceParams(motion='waypoints', theta=None, waypoints=rows)
    assert_allclose(w.angles_at(0.0), [0.5, 0.0], atol=1e-12)
    assert_allclose(w.angles_at(10.0), [0.5, 0.2], atol=1e-12)
    assert_allclose(w.angles_at(25.0), [0.7, 0.2], atol=1e-12)        # held after the last
    mid = w.direction_at(15.0)
    a, b = angles_to_direction(np.array([0.5, 0.2])), angles_to_direction(np.array([0.7, 0.2]))
    assert_allclose(np.arccos(mid @ a), np.arccos(mid @ b), atol=1e-12)   # slerp midpoint
    csv = tmp_path / 'w.csv'
    csv.write_text('t,theta1,theta2\n' + '\n'.join(','.join(map(str, r)) for r in rows) + '\n')
    assert_allclose(load_waypoints(csv), rows)
    yml = tmp_path / 'w.yaml'
    yml.write_text('waypoints:\n' + ''.join(f'  - {r}\n' for r in rows))
    f = SourceParams(motion='waypoints', theta=None, waypoints_file=str(yml))
    assert_allclose(f.angles_at(15.0), w.angles_at(15.0), atol=1e-12)


@pytest.mark.parametrize('kwargs, match', [
    (dict(motion='orbit'), 'unknown; allowed: static, drift'),
    (dict(theta=(0.1, np.nan)), 'theta'),
    (dict(motion='leo_pass', peak_elevation=2.0), 'peak_elevation'),
    (dict(motion='leo_pass', pass_duration=0.0), 'pass_duration'),
    (dict(motion='waypoints', waypoints=[[0, 0.1, 0.1], [0, 0.2, 0.2]]), 'increase strictly'),
    (dict(motion='waypoints', waypoints_file='/nonexistent.csv'), 'does not exist'),
])
def test_bad_source_params(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        SourceParams(**kwargs)


def test_beamwidth_from_dish_and_frequency():
    assert_allclose(np.rad2deg(pw.beamwidth_from_dish(1.2, 12e9)), 1.4573, atol=1e-4)
    prm = pw.PowerParams('gaussian', dish_diameter=1.2, frequency_hz=12e9)
    assert_allclose(prm.beamwidth, pw.beamwidth_from_dish(1.2, 12e9))
    with pytest.raises(ConfigError, match='go together'):
        pw.PowerParams('gaussian', dish_diameter=1.2)


def test_receiver_chain_floor_noise_quantisation():
    prm = pw.PowerParams('gaussian', peak_dbm=-60.0, floor_dbm=-100.0, quantization_db=0.1)
    src = angles_to_direction(np.array([0.5, 0.5]))
    on = pw.received_power(prm, np.array([0.5, 0.5]), src)
    assert_allclose(on, -60.0, atol=1e-9)
    off = np.array([0.5 + 0.013, 0.5])        # ~ -3.2 dB
    q = pw.received_power(prm, off, src)
    assert_allclose(q * 10, np.round(q * 10), atol=1e-9)         # on the 0.1 dB grid
    assert abs(q - pw.ideal_power(prm, off, src)) <= 0.05 + 1e-9
    dropout = pw.received_power(prm, np.array([0.5, 0.5]), src, beacon_db=-np.inf)
    assert_allclose(dropout, -100.0, atol=1e-9)                  # dropout: the floor
    noisy = pw.PowerParams('gaussian', peak_dbm=-60.0, noise_std=0.2)
    samples = pw.received_power(noisy, np.tile([0.5, 0.5], (20000, 1)), src, np.random.default_rng(3))
    assert_allclose(samples.std(), 0.2, rtol=0.03)


def test_beacon_fading_statistics_and_dropouts():
    b = Beacon(BeaconParams(fading_depth_db=1.0, fading_corr_time=2.0, dropouts=[[5.0, 6.0]]), seed=4)
    ts = np.arange(0, 2000, 0.1)
    levels = np.array([b.level_db(t) for t in ts])
    finite = np.isfinite(levels)
    assert np.all(~finite[(ts >= 5.0) & (ts < 6.0)]) and finite.sum() == len(ts) - 10
    fade = levels[finite]
    assert_allclose(fade.std(), 1.0, rtol=0.15)
    lag = int(2.0 / 0.1)
    rho = np.corrcoef(fade[:-lag], fade[lag:])[0, 1]
    assert_allclose(rho, np.exp(-1.0), atol=0.1)                  # correlation time 2 s
    again = Beacon(BeaconParams(fading_depth_db=1.0, fading_corr_time=2.0), seed=4)
    other = Beacon(BeaconParams(fading_depth_db=1.0, fading_corr_time=2.0), seed=4)
    assert [again.level_db(t) for t in ts[:50]] == [other.level_db(t) for t in ts[:50]]
