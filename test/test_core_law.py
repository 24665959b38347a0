"""ES law, dithers and power models."""
import numpy as np
import pytest
from numpy.testing import assert_allclose

from antenna_es.core import power as pw
from antenna_es.core.es_law import DITHERS, ESController, ESParams, dither_orthogonality
from antenna_es.core.geometry import angles_to_direction, direction_to_angles
from antenna_es.errors import ConfigError


@pytest.mark.parametrize('name', sorted(DITHERS))
def test_dithers_meet_the_orthogonality_condition(name):
    d = DITHERS[name]
    s = np.linspace(0, d.period, 10001)[:-1]
    u1, u2 = d.u(s)
    assert abs(u1.mean()) < 1e-3 and abs(u2.mean()) < 1e-3
    assert_allclose(dither_orthogonality(d), np.eye(2), atol=2e-3)


def test_orthogonality_check_rejects_a_bad_pair():
    from antenna_es.core.es_law import Dither
    bad = Dither('bad', 2 * np.pi, lambda s: (np.cos(s), np.cos(s)), 'same signal twice')
    g = dither_orthogonality(bad)
    assert abs(g[0, 1]) > 0.5


def test_law_is_eq_control():
    es = ESController(ESParams(k1=0.2, k2=0.1, epsilon=0.01, p0=1.0))
    p = 0.3
    for k in range(5):
        t = k * 0.002
        tau = es.step(t, p)
        h = 1.0 - p
        assert_allclose(tau, [0.2 / 0.01 * np.cos(t / 0.01) * h, 0.1 / 0.01 * np.sin(t / 0.01) * h], rtol=1e-12)


def test_phase_is_continuous_when_epsilon_changes():
    es = ESController(ESParams(epsilon=0.01))
    es.step(0.0, 0.0)
    es.step(0.05, 0.0)                     # phase 5
    es.update(epsilon=0.02)
    tau = es.step(0.07, 0.0)               # + 0.02 / 0.02 = 1 → phase 6
    assert_allclose(es.phase, 6.0)
    assert_allclose(tau[0], 0.2 / 0.02 * np.cos(6.0) * 1.0)
    # recomputing t/ε would have given phase 3.5: the dither would jump
    assert not np.isclose(np.cos(0.07 / 0.02), np.cos(6.0))


def test_nonpositive_cost_gives_zero_torque_and_is_counted():
    es = ESController(ESParams(p0=1.0))
    tau = es.step(0.0, np.array([0.5, 1.0, 2.0]))
    assert np.all(tau[1:] == 0.0) and np.any(tau[0] != 0.0)
    assert es.invalid_samples == 2


def test_saturation_limits_each_joint():
    es = ESController(ESParams(k1=0.2, k2=0.1, epsilon=0.01, p0=100.0, max_torque=(0.5, 0.25)))
    tau = es.step(0.0, 0.0)                # h = 100: τ1 = 2000 cos 0
    assert_allclose(tau, [0.5, 0.0])
    assert es.saturated_steps == 1


@pytest.mark.parametrize('kwargs, match', [
    (dict(epsilon=0.0), 'epsilon must be a finite number > 0'),
    (dict(epsilon=-1.0), 'epsilon'),
    (dict(epsilon=np.inf), 'epsilon'),
    (dict(k1=-0.1), 'k1 must be a finite number >= 0'),
    (dict(k2=np.nan), 'k2'),
    (dict(p0=np.nan), 'p0'),
    (dict(dither='triangle'), 'unknown; allowed: sincos'),
])
def test_bad_law_params_are_rejected(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        ESParams(**kwargs)
    es = ESController()
    before = es.params
    with pytest.raises(ConfigError):
        es.update(**kwargs)
    assert es.params == before              # a rejected value changes nothing


def test_paper_cost_and_direction_round_trip():
    theta_d = np.array([np.pi / 4, np.pi / 2])
    src = angles_to_direction(theta_d)
    assert_allclose(direction_to_angles(src), theta_d, atol=1e-15)
    prm = pw.PowerParams('paper')
    th = np.array([0.1, 0.2])
    h = 0.5 * np.sum((th - theta_d) ** 2) + 0.2
    assert_allclose(pw.ideal_power(prm, th, src), 1.0 - h, rtol=1e-14)
    assert_allclose(pw.cost(prm, th, src, p0=1.0), h, rtol=1e-12)


def test_gaussian_pattern_is_3db_down_at_half_beamwidth():
    prm = pw.PowerParams('gaussian', peak_dbm=-50.0, beamwidth=np.deg2rad(2.0))
    src = angles_to_direction(np.array([0.6, 0.3]))
    assert_allclose(pw.ideal_power(prm, np.array([0.6, 0.3]), src), -50.0, atol=1e-9)
    off = np.array([0.6 + np.deg2rad(1.0), 0.3])           # along θ1: α = θ1 offset
    assert_allclose(pw.ideal_power(prm, off, src), -53.0, atol=1e-9)


def test_airy_pattern_half_power_and_first_null():
    bw = np.deg2rad(2.0)
    prm = pw.PowerParams('airy', peak_dbm=-50.0, beamwidth=bw, floor_dbm=-200.0)
    src = angles_to_direction(np.array([0.5, 0.0]))
    at = lambda a: pw.ideal_power(prm, np.array([0.5 + a, 0.0]), src)
    assert_allclose(at(0.0), -50.0, atol=1e-9)
    assert_allclose(at(bw / 2), -50.0 - 10 * np.log10(2), atol=1e-6)
    # first null of (2 J1(u)/u)^2 at u = 3.8317: deep, then a sidelobe ~ −17.6 dB
    a_null = np.arcsin(3.8317 / pw.AIRY_HALF_POWER_U * np.sin(bw / 2))
    assert at(a_null) < -50.0 - 60.0
    sidelobe = max(at(a) for a in np.linspace(a_null * 1.05, a_null * 1.6, 200))
    assert_allclose(sidelobe, -50.0 - 17.57, atol=0.1)


def test_noise_is_seeded_and_needs_a_generator():
    prm = pw.PowerParams('paper', noise_std=0.01)
    src = angles_to_direction(np.array([0.7, 1.0]))
    a = pw.received_power(prm, np.zeros((4, 2)), src, np.random.default_rng(7))
    b = pw.received_power(prm, np.zeros((4, 2)), src, np.random.default_rng(7))
    assert_allclose(a, b, atol=0)
    assert np.std(a - pw.ideal_power(prm, np.zeros((4, 2)), src)) > 0
    with pytest.raises(ConfigError, match='seeded'):
        pw.received_power(prm, np.zeros(2), src)


def test_signal_lost_gate_holds_the_last_valid_cost():
    es = ESController(ESParams(p0=-57.0, p_min=-80.0, k1=1e-3, k2=1e-3))
    assert np.all(es.step(0.0, np.array([-99.0])) == 0.0)          # lost before any valid sample: zero
    tau_ok = es.step(0.002, np.array([-60.0]))
    tau_lost = es.step(0.004, np.array([-99.0]))                    # h held at 3 dB
    assert_allclose(tau_lost, (es.params.gains * es.dither() * 3.0 / es.params.epsilon)[None], rtol=1e-12)
    assert np.any(tau_ok != 0.0)
    assert es.lost_samples == 2 and es.invalid_samples == 2
    with pytest.raises(ConfigError, match='p_min must be below p0'):
        ESParams(p0=1.0, p_min=2.0)


@pytest.mark.parametrize('shape', [(), (7,), (3, 4)])
def test_batch_torque_has_the_batch_shape_and_the_scalar_numbers(shape):
    """τ comes back as (..., 2) for any batch shape, each entry exactly what one sample alone gives
    (the batch path builds it as (2, ...) and views it; the scalar path is step_one)."""
    rng = np.random.default_rng(3)
    power = rng.uniform(-1.0, 1.5, shape)                    # some h ≤ 0: zero torque, counted
    batch = ESController(ESParams(p0=1.0))
    tau = batch.step(0.0, power)
    tau = batch.step(0.004, power)
    assert tau.shape == shape + (2,)
    for idx in np.ndindex(*shape):
        one = ESController(ESParams(p0=1.0))
        one.step_one(0.0, float(power[idx]))
        assert one.step_one(0.004, float(power[idx])) == (tau[idx][0], tau[idx][1])
    assert batch.invalid_samples == 2 * int(np.count_nonzero(power >= 1.0))


def test_paper_power_with_given_source_angles_is_the_same():
    rng = np.random.default_rng(4)
    src = angles_to_direction(np.array([0.7, -2.0]))
    prm = pw.PowerParams('paper')
    theta = rng.uniform(-3, 3, (50, 2))
    want = pw.received_power(prm, theta, src)
    got = pw.received_power(prm, theta, src, source_angles=direction_to_angles(src))
    np.testing.assert_array_equal(got, want)
    err = theta - direction_to_angles(src)          # the formula before the per-component form
    np.testing.assert_array_equal(want, prm.p_ref - (0.5 * np.sum(err * err, axis=-1) + prm.offset))
    many = np.stack([angles_to_direction(np.array([0.7, -2.0])), angles_to_direction(np.array([1.1, 0.4]))])
    rows = pw.ideal_power(prm, theta[:2], many)     # one source direction per posture
    np.testing.assert_array_equal(rows, [pw.ideal_power(prm, theta[i], many[i]) for i in range(2)])
