"""core.fastpath gives the general per-sample paths' numbers bit for bit and leaves the same state.

The plant node steps a :class:`Trajectory`, checks it and measures with
:class:`PowerMeter`; the controller node screens with the :class:`Supervisor`,
steps the law and filters its torque.  The fast paths do each in one call for
the plain case, so each is driven here side by side with the general path.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from antenna_es.core.es_law import ESController, ESParams
from antenna_es.core.fastpath import PlantSample, plain_params, plain_power, plain_sample
from antenna_es.core.geometry import angles_to_direction
from antenna_es.core.plant import PlantParams, Trajectory, initial_state
from antenna_es.core.power import PowerMeter, PowerParams
from antenna_es.core.safety import SafetyParams, Supervisor

torque = st.floats(-5.0, 5.0)


@settings(max_examples=200, deadline=None)
@given(model=st.sampled_from(['paper', 'rigid']), th1=st.floats(0.05, 3.0), th2=st.floats(-3.1, 3.1),
       w1=st.floats(-2.0, 2.0), w2=st.floats(-2.0, 2.0), s1=st.floats(0.05, 3.0), s2=st.floats(-3.1, 3.1),
       taus=st.lists(st.tuples(torque, torque), min_size=1, max_size=5), steps=st.sampled_from([1, 2, 10]),
       offset=st.floats(0.0, 1.0))
def test_plant_sample_equals_step_finite_and_measure(model, th1, th2, w1, w2, s1, s2, taus, steps, offset):
    plant = PlantParams(model=model)
    power = PowerParams(offset=offset)
    x0 = initial_state(plant, np.array([[th1, th2]]), np.array([[w1, w2]]))[0]
    ref, fast = Trajectory(plant, x0), Trajectory(plant, x0)
    direction = angles_to_direction(np.array([s1, s2]))
    meter = PowerMeter(power)
    meter.set_source(direction)
    sample = PlantSample(plant, power, 1e-3, steps)
    sample.set_source(direction)
    for t1, t2 in taus:
        ref.tau[:, 0] = t1, t2
        ref.step(1e-3, steps)
        assert ref.finite()
        want = meter.measure(*ref.positions())
        got = sample(fast, t1, t2)
        assert got == want                                    # bit for bit, not approximately
        np.testing.assert_array_equal(fast.x, ref.x)
        np.testing.assert_array_equal(fast.tau, ref.tau)


def test_plant_sample_reports_a_diverged_state_as_nan():
    plant = PlantParams()
    traj = Trajectory(plant, initial_state(plant, np.array([[1.0, 0.5]]), np.array([[1e200, 1e200]]))[0])
    sample = PlantSample(plant, PowerParams(), 1e-3, 2)
    sample.set_source(angles_to_direction(np.array([1.0, 0.5])))
    assert math.isnan(sample(traj, 0.0, 0.0))
    assert not traj.finite()                                  # the diverged state is kept, as Trajectory would


@pytest.mark.parametrize('change, beacon, plain', [({}, 0.0, True), ({'noise_std': 0.1}, 0.0, False),
                                                   ({'model': 'gaussian'}, 0.0, False),
                                                   ({}, -3.0, False)])
def test_plain_power_only_for_the_noise_free_paper_model(change, beacon, plain):
    assert plain_power(dataclasses.replace(PowerParams(), **change), beacon) is plain


@pytest.mark.parametrize('law, safety, plain', [
    ({}, {}, True), ({'p_min': 0.1}, {}, False), ({'max_torque': (1.0, math.inf)}, {}, False),
    ({}, {'max_torque': (math.inf, 2.0)}, False), ({}, {'max_torque_rate': (5.0, 5.0)}, False),
    ({}, {'soft_limit_upper': (3.0, math.inf)}, False), ({}, {'resume_ramp_s': 0.0, 'power_timeout': 0.5}, True)])
def test_plain_params_exclude_every_gate_and_limit(law, safety, plain):
    assert plain_params(ESController(ESParams(**law)), SafetyParams(**safety)) is plain


def test_plain_params_refuse_a_law_of_its_own():
    class Other(ESController):                               # e.g. the baseline node's law
        pass
    assert not plain_params(Other(ESParams()), SafetyParams())


def _general(law: ESController, sup: Supervisor, state: dict, t: float, p: float) -> tuple[float, float]:
    """es_controller's general path for one sample (on_power's screening, then _control)."""
    if sup.accept_sample(t, p):
        state['power'] = p
    if sup.status.enabled and state['power'] is not None and not sup.is_stale(t):
        tau = law.step_one(t, state['power'])
    else:
        if law.t_last is not None:
            law.advance(t - law.t_last)
        law.t_last = t
        tau = (0.0, 0.0)
    return sup.command_pair(t, tau)


def _state(law: ESController, sup: Supervisor) -> tuple:
    return (law.phase, law.t_last, law.invalid_samples, law.lost_samples, law.saturated_steps,
            dataclasses.asdict(sup.status), sup._t_sample, sup._t_resume, sup._t_last, sup._last_tau)


# a sample stream: each event is (samples skipped before it, power, toggle enable before it)
event = st.tuples(st.sampled_from([0] * 8 + [1, 60]),
                  st.one_of(st.floats(0.0, 0.99), st.sampled_from([math.nan, math.inf, 1.5, 1e7])),
                  st.sampled_from([False] * 15 + [True]))


@settings(max_examples=200, deadline=None)
@given(events=st.lists(event, min_size=1, max_size=120), ramp=st.sampled_from([0.0, 0.02, 1.0]),
       dither=st.sampled_from(['sincos', 'sincos2', 'square']), stale_start=st.booleans())
def test_plain_sample_equals_the_general_path(events, ramp, dither, stale_start):
    prm, sprm = ESParams(dither=dither), SafetyParams(resume_ramp_s=ramp)
    assert plain_params(ESController(prm), sprm)
    pairs = []
    for _ in range(2):
        law, sup = ESController(prm), Supervisor(sprm)
        sup.status.stale = stale_start                       # (the lockstep node starts not stale)
        pairs.append((law, sup, {'power': None}))
    (law_a, sup_a, st_a), (law_b, sup_b, st_b) = pairs
    k, fast = 0, 0
    for skip, p, toggle in events:
        k += skip
        t = k / 500.0
        if toggle:
            for sup in (sup_a, sup_b):
                sup.set_enabled(not sup.status.enabled, t)
        want = _general(law_a, sup_a, st_a, t, p)
        got = plain_sample(law_b, sup_b, t, p)
        if got is None:
            got = _general(law_b, sup_b, st_b, t, p)
        else:
            fast += 1
            st_b['power'] = p
        assert got == want
        assert _state(law_b, sup_b) == _state(law_a, sup_a)
        k += 1
    if not stale_start and events[0][0] == 0 and 0.0 <= events[0][1] < 1.0 and not events[0][2]:
        assert fast >= 1                                     # a fresh valid first sample takes the fast path


def test_plain_sample_changes_nothing_outside_the_plain_case():
    law, sup = ESController(ESParams()), Supervisor(SafetyParams())
    sup.status.stale = False
    before = _state(law, sup)
    for p in (math.nan, 1.5, 2e6):                          # screened out, h <= 0, |p| > max_abs_power
        assert plain_sample(law, sup, 0.0, p) is None
        assert _state(law, sup) == before
    sup.set_enabled(False, 0.0)
    before = _state(law, sup)
    assert plain_sample(law, sup, 0.0, 0.5) is None
    assert _state(law, sup) == before
