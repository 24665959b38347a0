"""core.receiver: the delay, hold, rate, drops and filter on synthetic inputs, and the loop with it."""
import math

import numpy as np
import pytest

from antenna_es.core.loop import simulate
from antenna_es.core.receiver import Receiver, ReceiverParams
from antenna_es.core.scenario import load_scenario
from antenna_es.errors import ConfigError

RATE = 500.0


def ident(y):
    return y


def run(params, xs, rate=RATE, seed=0):
    rx = Receiver(params, rate, seed)
    out, new = [], []
    for k, x in enumerate(xs):
        new.append(rx.sample(k, x, ident))
        out.append(rx.value)
    return np.array(out), np.array(new), rx


def test_ideal_receiver_passes_every_sample_through():
    xs = np.random.default_rng(1).normal(size=50)
    out, new, rx = run(ReceiverParams(), xs)
    assert ReceiverParams().ideal
    np.testing.assert_array_equal(out, xs)
    assert new.all() and rx.delivered == 50


@pytest.mark.parametrize('latency_s, lag', [(0.02, 10), (0.006, 3), (0.0051, 3)])
def test_latency_delays_by_whole_samples_and_holds_the_history(latency_s, lag):
    xs = np.arange(40.0) + 1.0
    out, new, _ = run(ReceiverParams(latency_s=latency_s), xs)
    np.testing.assert_array_equal(out[lag:], xs[:-lag])       # the first sample arrives lag samples late
    np.testing.assert_array_equal(out[:lag], xs[0])            # before: the constant history
    assert not new[:lag].any() and new[lag:].all()


def test_reporting_rate_samples_and_holds():
    xs = np.arange(50.0)
    out, new, rx = run(ReceiverParams(rate_hz=100.0), xs)      # a report every 5th sample
    np.testing.assert_array_equal(out, 5 * (np.arange(50) // 5))
    assert np.flatnonzero(new).tolist() == list(range(0, 50, 5)) and rx.reports == 10


def test_a_rate_that_does_not_divide_the_sample_rate_reports_at_the_next_sample():
    xs = np.arange(200.0)
    _, new, rx = run(ReceiverParams(rate_hz=30.0), xs)
    k = np.flatnonzero(new)
    expected = [math.ceil(r * RATE / 30.0 - 1e-9) for r in range(len(k))]
    assert k.tolist() == expected
    assert rx.reports == len(expected)


def test_rate_and_latency_together():
    xs = np.arange(60.0)
    out, _, _ = run(ReceiverParams(rate_hz=100.0, latency_s=0.03), xs)     # 5-sample hold, 15 late
    for k in range(15, 60):
        assert out[k] == 5 * ((k - 15) // 5)


def test_filter_is_exact_on_a_ramp_and_settles_on_a_constant():
    tau, ts, c = 0.01, 1 / RATE, 3.0
    xs = c * ts * np.arange(200)
    out, _, _ = run(ReceiverParams(time_constant_s=tau), xs)
    t = ts * np.arange(200)
    # y(0) = x(0) = 0 with the history at rest: y(t) = c (t − τ) + c τ e^{−t/τ}
    np.testing.assert_allclose(out, c * (t - tau) + c * tau * np.exp(-t / tau), rtol=0, atol=1e-12)
    const, _, _ = run(ReceiverParams(time_constant_s=tau), np.full(20, 2.5))
    np.testing.assert_allclose(const, 2.5, rtol=0, atol=1e-14)


def test_filter_step_response_follows_the_exponential_between_samples_linearly():
    tau = 0.01
    xs = np.r_[0.0, np.ones(300)]
    out, _, _ = run(ReceiverParams(time_constant_s=tau), xs)
    t = np.arange(1, 301) / RATE
    # first-order hold: the input ramps 0 → 1 over the first period, then stays
    ts = 1 / RATE
    exact = 1 - (tau / ts) * (1 - np.exp(-ts / tau)) * np.exp(-(t - ts) / tau)
    np.testing.assert_allclose(out[1:], exact, atol=1e-12)


def test_drops_are_seeded_and_about_the_share_asked():
    xs = np.arange(5000.0)
    prm = ReceiverParams(drop_probability=0.2)
    out_a, new_a, rx = run(prm, xs, seed=3)
    out_b, _, _ = run(prm, xs, seed=3)
    out_c, _, _ = run(prm, xs, seed=4)
    np.testing.assert_array_equal(out_a, out_b)
    assert not np.array_equal(out_a, out_c)
    assert 0.17 < rx.dropped / rx.reports < 0.23
    assert rx.delivered + rx.dropped == rx.reports
    held = ~new_a
    np.testing.assert_array_equal(out_a[held][1:], out_a[np.flatnonzero(held)[1:] - 1])   # a drop holds


def test_jitter_delays_within_its_range_and_never_goes_back_in_time():
    xs = np.arange(3000.0)
    out, new, _ = run(ReceiverParams(rate_hz=100.0, latency_s=0.01, jitter_s=0.03), xs, seed=5)
    k = np.arange(3000)
    age = k - out                                   # samples since the held value was measured
    assert age[100:].min() >= 5 and age[100:].max() <= 5 + 15 + 5   # latency 5, jitter < 15, hold < 5
    assert np.all(np.diff(out) >= 0)                # a late, older report never replaces a newer one
    assert np.unique(age[100:]).size > 5            # the delay does vary


def test_batch_values_share_the_timing():
    xs = np.stack([np.arange(100.0), -np.arange(100.0)], axis=1)
    out, _, _ = run(ReceiverParams(rate_hz=50.0, latency_s=0.01, drop_probability=0.3), xs, seed=2)
    single, _, _ = run(ReceiverParams(rate_hz=50.0, latency_s=0.01, drop_probability=0.3), xs[:, 0], seed=2)
    np.testing.assert_array_equal(out[:, 0], single)
    np.testing.assert_array_equal(out[:, 1], -single)


@pytest.mark.parametrize('key, value, words', [
    ('rate_hz', -1.0, 'receiver.rate_hz must be a finite number >= 0'),
    ('latency_s', math.nan, 'receiver.latency_s must be a finite number >= 0'),
    ('jitter_s', 'abc', 'receiver.jitter_s must be a number'),
    ('drop_probability', 1.0, 'receiver.drop_probability must be in [0, 1)'),
])
def test_bad_receiver_parameters_are_named(key, value, words):
    with pytest.raises(ConfigError, match=words.replace('[', r'\[').replace(')', r'\)')):
        ReceiverParams(**{key: value})


def test_scenario_section_and_overrides():
    scn = load_scenario('paper', {'receiver.rate_hz': '100', 'receiver.latency_s': '0.02'})
    assert scn.receiver == ReceiverParams(rate_hz=100.0, latency_s=0.02)
    assert load_scenario('paper').receiver.ideal
    with pytest.raises(ConfigError, match='at most the sample rate'):
        load_scenario('paper', {'receiver.rate_hz': 1000})
    with pytest.raises(ConfigError, match="unknown key.*latency.*'receiver'"):
        load_scenario('paper', {'receiver.latency': 0.02})


def test_loop_with_a_receiver_answers_the_held_output():
    """The loop's law sees the receiver's output: with a report every 5th sample the recorded power
    changes only on report samples, and with a delay the run differs from the ideal one."""
    scn = load_scenario('paper', {'receiver.rate_hz': 100})
    res = simulate(scn, duration=0.5)
    p = res.power[:, 0]
    changed = np.flatnonzero(np.diff(p) != 0) + 1
    assert changed.size > 10 and np.all(changed % 5 == 0)
    ideal = simulate(load_scenario('paper'), duration=0.5)
    late_scn = load_scenario('paper', {'receiver.latency_s': 0.01})
    late = simulate(late_scn, duration=0.5)
    e = late.theta[:, 0] - late.source_theta                  # the power of its own posture, 5 samples on
    pattern = late_scn.power.p_ref - (0.5 * (e ** 2).sum(axis=1) + late_scn.power.offset)
    np.testing.assert_allclose(late.power[5:, 0], pattern[:-5], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(late.power[:5, 0], pattern[0])
    assert not np.allclose(late.theta, ideal.theta)
