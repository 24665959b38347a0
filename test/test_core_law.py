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


# -- the drive's fade at the receiver's floor (fade_time, with the p_min gate) --------------------
_DT = 0.002
_FADE = dict(k1=1e-3, k2=1.5e-3, epsilon=0.01, p0=-57.0, p_min=-97.0)


def _run(law: ESController, powers, t0: float = 0.0) -> np.ndarray:
    """τ (n, 2) for one sample a step at 1/_DT Hz, and the gain after each step (n,)."""
    out = np.empty((len(powers), 3))
    for k, p in enumerate(powers):
        out[k, :2] = law.step_one(t0 + k * _DT, float(p))
        out[k, 2] = law.drive_gain[0]
    return out


def test_the_drive_fades_in_from_zero_and_is_then_the_law_itself():
    fade_time = 0.1
    faded = ESController(ESParams(**_FADE, fade_time=fade_time))
    plain = ESController(ESParams(**_FADE))
    power = np.full(200, -60.0)                           # in the beam: above the gate
    got, want = _run(faded, power), _run(plain, power)
    gain = np.minimum(np.arange(200) * _DT / fade_time, 1.0)     # 0 at the first step (no time has passed)
    assert_allclose(got[:, 2], gain, rtol=0, atol=1e-12)
    assert_allclose(got[:, :2], want[:, :2] * gain[:, None], rtol=1e-12, atol=0)
    full = gain == 1.0
    assert full.sum() > 100 and np.array_equal(got[full, :2], want[full, :2])   # then bit for bit


def test_below_the_gate_the_drive_fades_out_on_the_held_cost_and_back_in_above():
    fade_time = 0.1
    law = ESController(ESParams(**_FADE, fade_time=fade_time))
    power = np.concatenate([np.full(100, -60.0), np.full(100, -100.0), np.full(100, -60.0)])
    got = _run(law, power)
    n = int(round(fade_time / _DT))                       # steps per fade
    gain = got[:, 2]
    assert gain[99] == 1.0
    assert_allclose(np.diff(gain[99:100 + n]), -_DT / fade_time, rtol=1e-9)    # linear, at 1/fade_time
    assert np.all(gain[100 + n:200] == 0.0) and np.all(got[100 + n:200, :2] == 0.0)
    assert_allclose(np.diff(gain[199:200 + n]), _DT / fade_time, rtol=1e-9)
    assert np.all(gain[200 + n:] == 1.0)
    # while it fades out, the dither runs on the cost held from before the floor: h = 3 dB, not 43
    k = np.arange(100, 100 + n)
    u1 = np.cos(k * _DT / _FADE['epsilon'])
    assert_allclose(got[k, 0], gain[k] * _FADE['k1'] / _FADE['epsilon'] * u1 * 3.0, rtol=1e-9, atol=1e-15)


@pytest.mark.parametrize('fade_time', [0.0, 0.05])
def test_the_gate_bounds_the_drive_whatever_the_receiver_reads(fade_time):
    """|τi| ≤ (ki/ε)(p0 − p_min) max|ui| for any reading (here to 100 dB below the floor); without the
    gate a reading far below the floor drives harder than that."""
    rng = np.random.default_rng(5)
    power = rng.choice([-60.0, -96.9, -99.0, -100.0, -200.0], 2000) + rng.normal(0, 0.5, 2000)
    bound = np.array([_FADE['k1'], _FADE['k2']]) / _FADE['epsilon'] * (_FADE['p0'] - _FADE['p_min'])
    tau = _run(ESController(ESParams(**_FADE, fade_time=fade_time)), power)[:, :2]
    assert np.all(np.abs(tau) <= bound * (1 + 1e-12))
    ungated = _run(ESController(ESParams(**{**_FADE, 'p_min': -np.inf})), power)[:, :2]
    assert np.any(np.abs(ungated) > bound)


def test_a_batch_member_fades_on_its_own_power():
    law = ESController(ESParams(**_FADE, fade_time=0.02))
    for k in range(20):
        tau = law.step(k * _DT, np.array([-60.0, -100.0]))
    assert law.drive_gain.tolist() == [1.0, 0.0]
    assert np.any(tau[0] != 0.0) and np.all(tau[1] == 0.0)    # the one at the floor never had a valid h


def test_setting_the_fade_at_run_time_does_not_cut_the_drive():
    law = ESController(ESParams(**_FADE))
    _run(law, np.full(10, -60.0))
    assert law.drive_gain[0] == 1.0
    law.update(fade_time=0.1)                             # from full drive, not from zero
    got = _run(law, np.full(10, -100.0), t0=10 * _DT)
    assert_allclose(got[:, 2], 1.0 - np.arange(1, 11) * _DT / 0.1, rtol=1e-9)
    law.update(fade_time=0.0)                             # off: full drive again
    assert law.drive_gain[0] == 1.0


@pytest.mark.parametrize('kwargs, match', [
    (dict(fade_time=-1.0), 'fade_time must be a finite number of seconds >= 0'),
    (dict(fade_time=np.inf), 'fade_time must be a finite number'),
    (dict(fade_time=np.nan), 'fade_time'),
    (dict(fade_time='1'), 'fade_time must be a number'),
    (dict(fade_time=1.0, p_min=-np.inf), 'fade_time .* needs p_min'),
])
def test_bad_fade_params_are_rejected(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        ESParams(**{**_FADE, **kwargs})
