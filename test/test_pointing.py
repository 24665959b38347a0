"""core.pointing: the modes: scenario section, the headless loop under the modes (acquire_ku's acceptance)
and the controller node's core with them."""
import math

import numpy as np
import pytest

from antenna_es.core.acquisition import plane_to_angles
from antenna_es.core.controller import Controller
from antenna_es.core.es_law import ESController
from antenna_es.core.geometry import angles_to_direction
from antenna_es.core.loop import simulate
from antenna_es.core.pointing import build_modes
from antenna_es.core.power import pointing_error
from antenna_es.core.safety import SafetyParams, Supervisor
from antenna_es.core.scenario import load_scenario
from antenna_es.errors import ConfigError


def starts(scn, radii, directions=8):
    """Postures ``radii`` beamwidths off the source on the sky, in ``directions`` directions."""
    src = np.array(scn.source.theta)
    ang = np.arange(directions) * 2 * np.pi / directions
    return np.concatenate([plane_to_angles(src, r * scn.power.beamwidth * np.stack([np.cos(ang), np.sin(ang)], 1))
                           for r in radii])


def acceptance(scn, res):
    """Per trajectory: (time from which the error stays < θ3dB/10, s; RMS pointing loss over the last 10 s,
    dB)."""
    alpha = pointing_error(res.theta, angles_to_direction(np.array(scn.source.theta))) / scn.power.beamwidth
    t_in = []
    for col in alpha.T:
        out = np.nonzero(col >= 0.1)[0]
        t_in.append(math.inf if len(out) and out[-1] == len(col) - 1 else res.t[out[-1] + 1] if len(out) else 0.0)
    loss = 12.0 * alpha[res.t >= res.t[-1] - 10.0] ** 2           # the gaussian pattern's loss, dB
    return np.array(t_in), np.sqrt(np.mean(loss ** 2, axis=0))


def test_modes_are_off_by_default_and_the_loop_says_none():
    scn = load_scenario('ku_1m2')
    assert not scn.modes.enabled
    res = simulate(scn, duration=0.1)
    assert res.mode is None and res.mode_events == ()


@pytest.mark.parametrize('overrides, words', [
    ({'modes.start_mode': 'LOST'}, 'start_mode'),
    ({'modes.colour': 1}, "unknown key.*colour.*in 'modes'"),
    ({'modes.search': {'extnt': 5}}, "unknown key.*extnt.*modes.search"),
    ({'modes.search': {'step': 3.0}}, r'modes.search.step must be'),
    ({'modes.lost_margin': 7.0}, 'hysteresis'),
    ({'modes.enabled': 'maybe'}, 'modes.enabled must be true or false'),
    ({'modes.track_bandwidth': 0}, 'modes.track_bandwidth must be'),
])
def test_a_bad_modes_section_is_named(overrides, words):
    with pytest.raises(ConfigError, match=words):
        load_scenario('acquire_ku', overrides)


def test_modes_need_a_db_pattern():
    with pytest.raises(ConfigError, match='needs a dB power model'):
        load_scenario('paper', {'modes.enabled': True})


def test_acquire_ku_from_a_few_starts_meets_the_acceptance():
    """Issue 16 on two starts (the grid: the slow test below): SEARCH → PEAKING, error < θ3dB/10 in
    under 60 s, steady RMS loss <= 0.1 dB; the recorded mode follows the events."""
    scn = load_scenario('acquire_ku')
    theta0 = np.concatenate([starts(scn, (5.0,), 8)[1:2], starts(scn, (3.0,), 8)[4:5]])
    res = simulate(scn, theta0, record_every=10)
    t_in, rms = acceptance(scn, res)
    assert np.all(t_in < 60.0) and np.all(rms <= 0.1), (t_in, rms, res.mode_events)
    for b, events in enumerate(res.mode_events):
        assert [e[1] for e in events] == ['SEARCH', 'PEAKING'] and 'acquired' in events[1][2]
        names = res.mode_names()[:, b]
        switch = np.searchsorted(res.t, events[1][0])
        assert set(names[:switch]) == {'SEARCH'} and set(names[switch + 1:]) == {'PEAKING'}


@pytest.mark.slow
def test_acquire_ku_from_every_start_within_five_beamwidths():
    """The whole grid: 8 directions at 1..5 θ3dB (40 starts)."""
    scn = load_scenario('acquire_ku')
    res = simulate(scn, starts(scn, (1.0, 2.0, 3.0, 4.0, 5.0)), record_every=10)
    t_in, rms = acceptance(scn, res)
    assert np.all(t_in < 60.0) and np.all(rms <= 0.1), (t_in.max(), rms.max())


def test_without_the_modes_the_same_start_stays_off():
    """What the modes add: the plain law from 4 θ3dB off does not find the beacon."""
    scn = load_scenario('acquire_ku', {'modes.enabled': False})
    res = simulate(scn, duration=30.0, record_every=25)
    t_in, _ = acceptance(scn, res)
    assert t_in[0] == math.inf


def _controller(scn, soft=None):
    law = ESController(scn.es)
    modes = build_modes(scn.modes, law, scn.plant, scn.power.beamwidth, scn.power.floor_dbm, soft)
    return Controller(law, Supervisor(SafetyParams()), scn.rate_hz, lockstep=True, modes=modes)


def test_the_controller_waits_for_the_encoders_then_searches_and_says_when_none_come():
    scn = load_scenario('acquire_ku')
    ctl = _controller(scn)
    lines = []
    for k in range(400):                         # 0.8 s of floor samples, no joint state
        t = k / scn.rate_hz
        ctl.receive(t, -100.0, t)
        tau = ctl.command(t)
        lines += ctl.sent(t, t)
        assert tau == (0.0, 0.0)
    assert any('needs the encoders' in text for _, text in lines), lines
    level, message, values = ctl.status(None, realtime_clock=False)
    assert values['mode'] == 'LOST' and 'mode LOST needs /joint_states' not in message   # started without
    assert 'SEARCH needs /joint_states' in message
    ctl = _controller(scn)
    theta = np.array(scn.initial_position)
    for k in range(50):
        t = k / scn.rate_hz
        ctl.joint_state(t, theta, [0.0, 0.0])
        ctl.receive(t, -100.0, t)
        ctl.command(t)
        lines = ctl.sent(t, t)
        if k == 0:
            assert lines == [('info', 'mode SEARCH: start (t 0.000 s)')]
    level, message, values = ctl.status(None, realtime_clock=False)
    assert values['mode'] == 'SEARCH' and float(values['mode_since_s']) == pytest.approx(49 / scn.rate_hz)


def test_requests_through_the_controller():
    scn = load_scenario('acquire_ku', {'modes.start_mode': 'PEAKING'})
    ctl = _controller(scn)
    ctl.receive(0.0, -60.0, 0.0)
    ctl.command(0.0)
    assert 'no joint state' in ctl.request_mode('SEARCH', 0.0)
    assert 'PROGRAM needs an ephemeris' in ctl.request_mode('PROGRAM', 0.0)
    assert ctl.request_mode('HOLD', 0.002) is None and ctl.modes.mode == 'HOLD'
    ctl.joint_state(0.004, [0.03, 2.8], [0.0, 0.0])          # 1.7° off the zenith: no search there
    assert 'min_zenith' in ctl.request_mode('SEARCH', 0.004) and ctl.modes.mode == 'HOLD'
    plain = Controller(ESController(scn.es), Supervisor(SafetyParams()), scn.rate_hz, lockstep=True)
    assert 'modes.enabled false' in plain.request_mode('PEAKING', 0.0)


def test_program_mode_follows_the_ephemeris_on_a_tle_source():
    """leo_tle with the modes on, starting 3 θ3dB off in PROGRAM: the servo on the controller's ephemeris
    (2 s old) brings the dish onto the satellite, where the beacon is present and ES peaking takes over."""
    scn = load_scenario('leo_tle', {'modes.enabled': True, 'modes.start_mode': 'PROGRAM'})
    theta0 = plane_to_angles(scn.source.angles_at(0.0), [0.0, 3.0 * scn.power.beamwidth])
    res = simulate(scn, theta0, duration=6.0, record_every=50)
    alpha = pointing_error(res.theta, np.stack([scn.source.direction_at(t) for t in res.t])) / scn.power.beamwidth
    events = res.mode_events[0]
    assert alpha[0, 0] == pytest.approx(3.0, rel=0.01)
    assert [e[1] for e in events] == ['PROGRAM', 'PEAKING'] and events[1][2] == 'beacon back', events
    assert alpha[-1, 0] < 0.5
