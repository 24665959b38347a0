"""The nodes' per-sample entries into the core give the numbers of its batch entries.

The plant node measures with :class:`PowerMeter` and steps a :class:`Trajectory`;
the controller node calls :meth:`ESController.step_one`.  The headless reference
(``core.loop``) takes the batch entries of the same implementations, and lockstep
SIL must match it to 1e-9 rad, so each pair is compared here.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from antenna_es.core.es_law import DITHERS, ESController, ESParams
from antenna_es.core.geometry import angles_to_direction
from antenna_es.core.plant import PlantParams, Trajectory, initial_state, joint_velocities, rk4_step_cm
from antenna_es.core.power import PowerMeter, PowerParams, received_power

angle1 = st.floats(0.05, 3.0)
angle2 = st.floats(-3.1, 3.1)


@settings(max_examples=300, deadline=None)
@given(model=st.sampled_from(['paper', 'gaussian', 'airy']), th1=angle1, th2=angle2, s1=angle1, s2=angle2,
       near=st.booleans(), noise=st.sampled_from([0.0, 0.3]), quant=st.sampled_from([0.0, 0.1]),
       beacon=st.sampled_from([0.0, -3.5, -math.inf]), seed=st.integers(0, 2 ** 32))
def test_power_meter_equals_received_power(model, th1, th2, s1, s2, near, noise, quant, beacon, seed):
    if model == 'paper':
        quant, beacon = 0.0, 0.0
    prm = PowerParams(model=model, noise_std=noise, quantization_db=quant, beamwidth=0.05)
    src = np.array([s1, s2])
    theta = src + np.array([0.01, -0.02]) if near else np.array([th1, th2])   # main lobe and far out
    d = angles_to_direction(src)
    meter = PowerMeter(prm)
    meter.set_source(d)
    want = received_power(prm, theta[None, :], d, np.random.default_rng(seed), beacon)[0]
    got = meter.measure(float(theta[0]), float(theta[1]), np.random.default_rng(seed), beacon)
    assert isinstance(got, float)
    assert got == pytest.approx(want, rel=1e-12, abs=1e-12)


def test_power_meter_paper_is_exact_and_needs_a_source():
    prm = PowerParams()
    meter = PowerMeter(prm)
    with pytest.raises(Exception, match='set_source'):
        meter.measure(0.1, 0.2)
    d = angles_to_direction(np.array([np.pi / 4, np.pi / 2]))
    meter.set_source(d)
    rng = np.random.default_rng(0)
    for th in rng.uniform([0, -3], [3, 3], (200, 2)):
        assert meter.measure(*th) == received_power(prm, th[None, :], d)[0]


@pytest.mark.parametrize('model', ['paper', 'rigid'])
def test_trajectory_steps_exactly_as_rk4_step_cm(model):
    plant = PlantParams(model=model)
    x0 = initial_state(plant, np.array([[1.9775, 0.7854]]), np.array([[0.3, -0.2]]))
    traj = Trajectory(plant, x0[0])
    x_ref = np.ascontiguousarray(x0.T)
    rng = np.random.default_rng(1)
    for _ in range(300):
        tau = rng.normal(0.0, 2.0, 2)
        traj.tau[:, 0] = tau
        traj.step(1e-3, 2)
        x_ref = rk4_step_cm(plant, x_ref, tau.reshape(2, 1), 1e-3, 2)
        np.testing.assert_array_equal(traj.x, x_ref)
    assert traj.positions() == (x_ref[0, 0], x_ref[1, 0])
    np.testing.assert_allclose(traj.velocities(), joint_velocities(plant, x_ref.T)[0], rtol=1e-15, atol=1e-15)
    assert traj.finite()
    traj.x[2, 0] = np.nan
    assert not traj.finite()
    traj.x[2, 0], traj.x[3, 0] = np.inf, -np.inf          # opposite infinities (their sum is nan)
    assert not traj.finite()
    traj.x[3, 0] = 0.0
    assert not traj.finite()


_FORMULAS = {
    'sincos': lambda ph: (np.cos(ph), np.sin(ph)),
    'sincos2': lambda ph: (2.0 * np.cos(2.0 * ph), 2.0 * np.sin(2.0 * ph)),
    'square': lambda ph: (np.sqrt(6.0) / np.pi * np.sign(np.cos(ph)), np.sqrt(6.0) / np.pi * np.sign(np.sin(ph))),
}


@pytest.mark.parametrize('name', sorted(DITHERS))
def test_compiled_dithers_are_their_formulas_for_arrays_and_single_phases(name):
    phases = np.random.default_rng(2).uniform(-1e3, 1e3, 5000)
    phases[:4] = [0.0, np.pi / 2, np.pi, -np.pi / 2]          # the square wave's edges
    want = np.array(_FORMULAS[name](phases))
    got = np.array(DITHERS[name].u(phases))
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-15)
    assert np.array(DITHERS[name].u(phases.reshape(50, 100))).shape == (2, 50, 100)
    law = ESController(ESParams(dither=name, epsilon=1.0))
    for ph in phases[:50]:
        law.advance_to(0.0)
        law.advance_to(float(ph))                              # phase 0 + ph / 1
        np.testing.assert_allclose(law.dither_one(), _FORMULAS[name](ph), rtol=0, atol=1e-15)
        law = ESController(ESParams(dither=name, epsilon=1.0))


@settings(max_examples=120, deadline=None)
@given(k1=st.floats(0, 1), k2=st.floats(0, 1), eps=st.floats(0.005, 0.05),
       dither=st.sampled_from(sorted(DITHERS)), m1=st.sampled_from([math.inf, 2.0]),
       m2=st.sampled_from([math.inf, 1.5]), gate=st.booleans(), fade=st.sampled_from([0.0, 0.05]),
       seed=st.integers(0, 2 ** 32))
def test_step_one_equals_step(k1, k2, eps, dither, m1, m2, gate, fade, seed):
    prm = ESParams(k1=k1, k2=k2, epsilon=eps, p0=1.0, dither=dither, max_torque=(m1, m2),
                   p_min=0.3 if gate else -math.inf, fade_time=fade if gate else 0.0)
    a, b = ESController(prm), ESController(prm)
    rng = np.random.default_rng(seed)
    t = 0.0
    for _ in range(150):
        t += 0.002
        p = float(rng.choice([rng.uniform(0.0, 1.2), 0.1, 1.0, 1.5]))   # valid, lost, h = 0, h < 0
        want = a.step(t, p)
        got = b.step_one(t, p)
        assert got == (want[0], want[1])
    assert (b.invalid_samples, b.lost_samples, b.saturated_steps, b.phase) == \
        (a.invalid_samples, a.lost_samples, a.saturated_steps, a.phase)
    assert b.dither_one() == tuple(a.dither())
    assert b.drive_gain.tolist() == a.drive_gain.tolist()
