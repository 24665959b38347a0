"""Safety supervisor: watchdog, ramp, saturation, rate limit, soft limits, screening."""
import numpy as np
import pytest
from numpy.testing import assert_allclose

from antenna_es.core.safety import SafetyParams, Supervisor
from antenna_es.errors import ConfigError

DT = 0.002


def run(sup, t0, t1, tau, sample_every=None):
    out = []
    t = t0
    while t < t1 - 1e-12:
        if sample_every:
            sup.accept_sample(t, -60.0)
        out.append((t, sup.command(t, tau)))
        t += DT
    return out


def test_watchdog_zeroes_within_one_period_after_the_timeout_and_ramps_back():
    sup = Supervisor(SafetyParams(power_timeout=0.1, resume_ramp_s=0.5))
    tau = np.array([1.0, -1.0])
    run(sup, 0.0, 1.0, tau, sample_every=True)                      # stream on
    assert_allclose(sup.command(1.0, tau), tau)                      # ramp done
    out = run(sup, 1.0 + DT, 1.5, tau)                               # stream gone after t = 0.998
    after = [tau_t for t, tau_t in out if t > 0.998 + 0.1 + DT]
    assert after and all(np.all(x == 0.0) for x in after)
    assert sup.status.stale and sup.status.stale_events == 1
    back = run(sup, 1.5, 2.2, tau, sample_every=True)
    mags = np.array([abs(x[0]) for _, x in back])
    assert mags[0] == 0.0 and np.all(np.diff(mags) >= -1e-12)        # no jump: ramps up from zero
    assert mags[-1] == pytest.approx(1.0) and np.max(np.diff(mags)) <= DT / 0.5 + 1e-9


def test_bad_samples_are_dropped_and_counted():
    sup = Supervisor()
    for p in (np.nan, np.inf, -np.inf, 2e6, -1e7):
        assert not sup.accept_sample(0.0, p)
    assert sup.status.samples_dropped == 5
    assert sup.is_stale(0.0)                                          # none refreshed the watchdog
    assert sup.accept_sample(0.0, 999_999.0)


def test_disabled_publishes_zero_and_enable_ramps():
    sup = Supervisor(SafetyParams(resume_ramp_s=0.2), enabled=False)
    out = run(sup, 0.0, 0.5, np.array([0.3, 0.3]), sample_every=True)
    assert all(np.all(x == 0.0) for _, x in out)
    sup.set_enabled(True, t=0.5)
    sup.accept_sample(0.5, -60.0)
    assert sup.command(0.5, [0.3, 0.3])[0] == 0.0
    sup.accept_sample(0.6, -60.0)
    assert sup.command(0.6, [0.3, 0.3])[0] == pytest.approx(0.15)


def test_saturation_and_rate_limit():
    sup = Supervisor(SafetyParams(max_torque=(0.5, 0.2), max_torque_rate=(10.0, 10.0), resume_ramp_s=0.0))
    sup.accept_sample(0.0, 0.0)
    assert_allclose(sup.command(0.0, [3.0, -3.0]), [0.0, 0.0])         # first call: no dt yet → held at 0
    x = sup.command(DT, [3.0, -3.0])
    assert_allclose(x, [0.02, -0.02])                                  # 10 N·m/s · 2 ms
    for k in range(2, 200):
        sup.accept_sample(k * DT, 0.0)
        x = sup.command(k * DT, [3.0, -3.0])
    assert_allclose(x, [0.5, -0.2]) and sup.status.saturating


def test_soft_limits_zero_only_outward_torque_and_need_fresh_joint_states():
    sup = Supervisor(SafetyParams(soft_limit_lower=(-1.0, -2.0), soft_limit_upper=(1.0, 2.0),
                                  joint_state_timeout=0.5, resume_ramp_s=0.0))
    sup.accept_sample(0.0, 0.0)
    sup.joint_state(0.0, [1.2, 0.0])                                   # beyond the θ1 upper limit
    assert_allclose(sup.command(0.0, [0.4, 0.4]), [0.0, 0.4])          # outward τ1 zeroed
    assert_allclose(sup.command(0.002, [-0.4, 0.4]), [-0.4, 0.4])      # inward τ1 allowed
    sup.accept_sample(1.0, 0.0)
    assert_allclose(sup.command(1.0, [0.4, 0.4]), [0.4, 0.4])          # joint states stale: check off
    assert 'joint_states_stale' in sup.status.flags and not sup.status.limits_checked


@pytest.mark.parametrize('kwargs, match', [
    (dict(max_torque=(0.0, 1.0)), 'max_torque'),
    (dict(max_torque_rate=(np.nan, 1.0)), 'max_torque_rate'),
    (dict(power_timeout=0.0), 'power_timeout'),
    (dict(resume_ramp_s=-1.0), 'resume_ramp_s'),
    (dict(soft_limit_lower=(1.0, 0.0), soft_limit_upper=(0.5, 1.0)), 'below soft_limit_upper'),
])
def test_bad_safety_params(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        SafetyParams(**kwargs)
