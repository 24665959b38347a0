"""core.realtime: the plant's realtime loop on a synthetic wall clock (no ROS, no sleeping)."""
from __future__ import annotations

import numpy as np
import pytest

from antenna_es.core.pacing import LATE_WARN_SHARE
from antenna_es.core.plant import PlantParams
from antenna_es.core.power import PowerParams
from antenna_es.core.realtime import RealtimeLoop
from antenna_es.core.simulator import PlantSimulation

P = 0.002                    # 500 Hz
W0 = 1000.0                  # wall time of the start
A, B, C = (0.5, -0.2), (-0.3, 0.4), (0.1, 0.1)


class Clock:
    def __init__(self, t: float) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


def _loop(rtf: float = 1.0) -> RealtimeLoop:
    sim = PlantSimulation(PlantParams(), PowerParams(), 1 / P, 2 / P, [0.5, 1.0], [0.0, 0.0], 0)
    loop = RealtimeLoop(sim, rtf)
    loop.restart(W0)
    return loop


def _drive(loop: RealtimeLoop, wakes: list[float], arrivals: list[tuple[float, tuple[float, float]]]) -> list[int]:
    """Wake the loop at the wall times ``wakes`` (s after W0), delivering each arrival (wall s after W0,
    torque) before the first wake after it; the sample counts published."""
    clock, published = Clock(W0), []
    queue = sorted(arrivals)
    for wake in wakes:
        while queue and queue[0][0] <= wake:
            at, tau = queue.pop(0)
            loop.command(W0 + at, *tau)
        clock.t = W0 + wake
        loop.advance(clock, lambda: published.append(loop.sim.k))
    return published


ARRIVALS = [(0.0006, A), (0.0027, B), (0.0046, C), (0.0081, A)]


def test_waking_late_gives_the_trajectory_of_waking_on_time():
    """The command in force over each interval is the one that had arrived by then, however late the
    plant integrates it: waking 0.1 ms after each period against 3.9 ms late and catching up."""
    on_time, late = _loop(), _loop()
    _drive(on_time, [k * P + 0.0001 for k in range(1, 6)], ARRIVALS)
    published = _drive(late, [0.0059, 0.0099, 0.0101], ARRIVALS)       # two, two, then one period
    assert late.sim.k == on_time.sim.k == 5 and published == [1, 2, 3, 4, 5]
    np.testing.assert_array_equal(late.sim.traj.x, on_time.sim.traj.x)
    assert (on_time.periods, on_time.late, on_time.schedule.resets) == (5, 0, 0)
    assert (late.periods, late.late) == (5, 4)        # 3.9, 1.9, 3.9 and 1.9 ms late; the last 0.1 ms
    assert late.max_lateness == pytest.approx(0.0039)


def test_a_stall_restarts_the_schedule_counts_the_skipped_periods_and_warns_once():
    loop, clock, notes = _loop(), Clock(W0), []
    loop.command(W0 + 0.0005, *A)
    clock.t = W0 + 0.0021
    loop.advance(clock, lambda: None, warn=notes.append)
    assert loop.sim.k == 1 and notes == []
    loop.command(W0 + 0.003, *B)                      # arrives, then the plant stalls for 20 ms
    clock.t = W0 + 0.0231
    loop.advance(clock, lambda: None, warn=notes.append)     # two periods caught up, then 17.1 ms behind
    assert loop.sim.k == 3 and loop.schedule.resets == 1 and loop.skipped == 8
    (note,) = notes
    assert 'cannot keep real_time_factor 1' in note and '17.1 ms behind' in note
    loop.command(W0 + 0.0232, *C)                     # after the restart: in force from its arrival
    clock.t = W0 + 0.0252
    loop.advance(clock, lambda: None, warn=notes.append)
    assert loop.sim.k == 4 and loop.sim.torque == C and len(notes) == 1
    warning, values = loop.status()
    assert values['schedule_resets'] == 1 and values['periods_skipped'] == 8 and values['periods_late'] == 2
    assert '10 of the last 12 periods late (> 1 ms) or skipped' in warning
    assert values['late_threshold_s'] == '0.001000' and values['scheduling'] == 'normal'


def test_status_warns_only_above_the_share_and_over_the_last_interval():
    loop, clock = _loop(), Clock(W0)
    n = int(2 / LATE_WARN_SHARE)                      # periods: one late one is half the share
    for k in range(1, n + 1):
        clock.t = W0 + k * P + (0.0015 if k == 7 else 0.0001)
        loop.advance(clock, lambda: None)
    warning, values = loop.status()
    assert warning is None and values['periods_late'] == 1
    for k in range(n + 1, n + 11):                    # 10 periods, 3 late
        clock.t = W0 + k * P + (0.0012 if k % 4 == 0 else 0.0001)
        loop.advance(clock, lambda: None)
    warning, values = loop.status()
    assert values['periods_late'] == 1 + 2 and '2 of the last 10 periods late' in warning


def test_commands_during_a_pause_take_effect_at_the_restart_and_invalid_ones_are_refused():
    loop, clock = _loop(), Clock(W0)
    clock.t = W0 + 0.0021
    loop.advance(clock, lambda: None)
    assert not loop.command(W0 + 0.003, float('nan'), 0.0) and loop.held.pending == 0
    assert loop.command(W0 + 0.5, *B)                 # paused meanwhile: booked far ahead of sim time
    loop.restart(W0 + 1.0)                            # unpaused at 1 s: B is in force from now
    clock.t = W0 + 1.0021
    loop.advance(clock, lambda: None)
    assert loop.sim.k == 2 and loop.sim.torque == B and loop.held.pending == 0


def test_advance_stops_at_the_last_sample_without_publishing_it():
    loop, clock, published = _loop(), Clock(W0 + 0.0041), []
    loop.advance(clock, lambda: published.append(loop.sim.k), last=1)
    assert loop.sim.k == 1 and published == []
