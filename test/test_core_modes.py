"""core.modes: presence with hysteresis and dwell, loss policies, hand-over blends, the search flow."""
import math

import numpy as np
import pytest

from antenna_es.core.acquisition import Acquisition, SearchParams
from antenna_es.core.modes import ModeManager, ModeParams
from antenna_es.errors import ConfigError

DT = 0.002
FLOOR = -100.0


def law(t, p):                     # a stand-in law whose torque shows the power it was given
    return (p - FLOOR, -(p - FLOOR))


class Pattern:
    """A straight pass along θ2 from the centre at 0.2 rad/s."""
    def __init__(self, centre, t0):
        self.centre, self.t0 = centre, t0

    def target(self, t):
        return self.centre + np.array([0.0, 0.2 * (t - self.t0)]), np.array([0.0, 0.2]), np.zeros(2)


def manager(**kw):
    calls = {'advance': 0}

    def advance(t):
        calls['advance'] += 1
    track = kw.pop('track', lambda th, thd, target: tuple(100.0 * (target[0] - th)))
    search = None if kw.pop('no_search', False) else Pattern
    program = kw.pop('program', None)
    m = ModeManager(ModeParams(floor=FLOOR, **kw), law, advance, track=track, search=search, program=program)
    return m, calls


def run(m, powers, t0=0.0, theta=None, theta_dot=None):
    out = []
    for i, p in enumerate(powers):
        out.append(m.step(t0 + i * DT, p, theta, theta_dot))
    return np.array(out)


def test_loss_needs_the_dwell_and_return_needs_the_acquire_margin():
    m, _ = manager(dwell_s=0.1, blend_s=0.0)
    run(m, [-60.0] * 10)
    assert m.mode == 'PEAKING' and m.present
    run(m, [-98.0] * 40, t0=10 * DT)            # below floor + 3 for 0.08 s: not yet
    assert m.mode == 'PEAKING'
    tau = run(m, [-98.0] * 20, t0=50 * DT)
    assert m.mode == 'LOST' and m.events[-1][2] == 'beacon lost (loss_policy hold)'
    assert tau[-1][0] == pytest.approx(40.0)     # LOST: the law runs on the last present power (-60)
    run(m, [-95.0] * 200, t0=70 * DT)           # between the margins (hysteresis): still lost
    assert m.mode == 'LOST'
    run(m, [-93.0] * 60, t0=270 * DT)           # floor + 6 or more for the dwell: back
    assert m.mode == 'PEAKING' and m.events[-1][2] == 'beacon back'


def test_a_start_at_the_floor_is_lost_at_once_and_holds_zero_torque():
    m, calls = manager()
    tau = run(m, [-99.5] * 50)
    assert m.mode == 'LOST' and np.all(tau == 0.0) and calls['advance'] > 0


def test_every_switch_blends_the_torque():
    m, _ = manager(dwell_s=0.0, blend_s=0.1, loss_policy='program', program=lambda t: (np.zeros(2), np.zeros(2),
                                                                                         np.zeros(2)))
    theta = np.array([0.5, 0.5])
    tau = np.array([m.step(i * DT, -60.0 if i < 100 else -99.0, theta, np.zeros(2)) for i in range(300)])
    assert m.mode == 'PROGRAM'
    jumps = np.abs(np.diff(tau, axis=0)).max()
    assert jumps < 0.05 * np.abs(tau).max()      # law (40) → track (-50): over 50 periods, no step
    np.testing.assert_allclose(tau[-1], [-50.0, -50.0])


def test_search_after_a_timeout_then_acquire_at_the_best_angles():
    """Lost with loss_policy search: after search_after_s the acquisition search runs (the dish where
    its target is: perfect tracking) and hands over to PEAKING at rest near the beacon."""
    bw = 0.0254
    beacon = np.array([0.96, 2.8])

    def power(theta):
        alpha = np.linalg.norm((theta - beacon) * [1.0, np.sin(beacon[0])])
        return 10 * np.log10(10 ** ((-60.0 - 12 * (alpha / bw) ** 2) / 10) + 10 ** (FLOOR / 10))

    def search(centre, t0):
        return Acquisition(SearchParams(), bw, centre, t0, floor_dbm=FLOOR)

    m = ModeManager(ModeParams(floor=FLOOR, dwell_s=0.05, loss_policy='search', search_after_s=1.0), law,
                    lambda t: None, track=lambda th, thd, target: (0.0, 0.0), search=search)
    theta = beacon + np.array([2.5 * bw, 0.0])            # 2.5 beamwidths off: at the floor
    for i in range(int(40.0 / DT)):
        t = i * DT
        m.step(t, power(theta), theta, np.zeros(2))
        if m.mode == 'SEARCH':
            theta = m.target.theta
        if m.mode == 'PEAKING' and len(m.events) > 2:
            break
    modes = [e[1] for e in m.events]
    assert modes[:3] == ['PEAKING', 'LOST', 'SEARCH'] and modes[-1] == 'PEAKING', m.events
    assert m.events[2][0] == pytest.approx(1.0, abs=2 * DT)
    assert 'acquired' in m.events[-1][2]
    alpha = np.linalg.norm((theta - beacon) * [1.0, np.sin(beacon[0])])
    assert alpha < 0.1 * bw


def test_requests_and_their_refusals():
    m, _ = manager(no_search=True)
    m.step(0.0, -60.0)
    assert 'cannot be commanded' in m.request('LOST', 0.0)
    assert 'SEARCH needs a search pattern' in m.request('SEARCH', 0.0, np.zeros(2))
    assert 'PROGRAM needs an ephemeris' in m.request('PROGRAM', 0.0)
    assert m.request('HOLD', 0.01) is None and m.mode == 'HOLD'
    tau = run(m, [-70.0] * 5, t0=1.0)
    assert tau[-1][0] == pytest.approx(40.0)     # HOLD: the cost of the last peaking sample (-60)


@pytest.mark.parametrize('kw, words', [
    ({'lost_margin': 7.0}, 'must be >= 0 and below acquire_margin'),
    ({'loss_policy': 'pray'}, "loss_policy 'pray' is unknown; allowed: hold, program, search"),
    ({'loss_policy': 'search'}, 'needs a finite search_after_s'),
    ({'dwell_s': -1.0}, 'modes.dwell_s must be >= 0'),
    ({'floor': math.nan}, 'modes.floor must be a finite number'),
    ({'start_mode': 'LOST'}, 'not a mode to start in'),
])
def test_bad_mode_parameters_are_named(kw, words):
    with pytest.raises(ConfigError, match=words):
        ModeParams(**kw)
