"""core.pacing: the paced loop's schedule keeps its grid and drops the slots a late tick overran."""
import pytest

from antenna_es.core.pacing import next_slot

P = 0.002


@pytest.mark.parametrize('now, expect, missed', [
    (10.0005, 10.002, 0),          # on time: the next slot
    (10.0019, 10.002, 0),          # late, but before the next slot: the grid is kept (a short period)
    (10.002, 10.004, 1),           # at the next slot: that one is dropped, not sent at once
    (10.0052, 10.006, 2),          # a 5.2 ms stall: two slots dropped, back on the grid
])
def test_next_slot(now, expect, missed):
    nxt, n = next_slot(10.0, now, P)
    assert n == missed and nxt == pytest.approx(expect, abs=1e-12)
    assert nxt > now                                 # never a slot in the past: no bunched ticks


def test_realtime_schedule_catches_up_at_most_twice_and_restarts_when_far_behind():
    from antenna_es.core.pacing import RealtimeSchedule
    pace = RealtimeSchedule(rtf=2.0, period=0.01)
    pace.restart(wall=100.0, t=0.0)
    assert pace.steps(100.0, 0.0) == 0 and pace.wait(100.0, 0.0) == pytest.approx(0.005)
    assert pace.steps(100.012, 0.0) == 2                    # 0.024 s due: two periods (at most two)
    assert pace.steps(101.0, 0.0) == 2                      # 2 s due: still two at a time
    assert pace.behind(100.012, 0.02) is None and pace.resets == 0
    lag = pace.behind(101.0, 0.02)                          # 1.98 s behind: restart from t = 0.02
    assert lag == pytest.approx(1.98) and pace.resets == 1
    assert pace.due(101.0) == pytest.approx(0.02) and pace.steps(101.0, 0.02) == 0


def test_late_ticks_against_given_slots_count_late_ticks_and_missed_slots():
    from antenna_es.core.pacing import LateTicks
    lt = LateTicks(P)                                  # late: more than half a period (1 ms) after the slot
    assert lt.threshold == pytest.approx(0.001)
    for slot, t in [(10.000, 10.0001), (10.002, 10.0024), (10.004, 10.0053),   # on time, 0.4 ms, 1.3 ms late
                    (10.010, 10.0101),                                       # slots 10.006 and 10.008 dropped
                    (10.012, 10.0135)]:                                      # 1.5 ms late
        lt.tick(t, slot)
    assert (lt.ticks, lt.late, lt.missed, lt.slots) == (5, 2, 2, 7)
    assert lt.max_lateness == pytest.approx(0.0015)


def test_late_ticks_of_a_timer_on_the_first_ticks_grid():
    """A sim-time timer ticks on /clock: on the grid, or a slot later when /clock went on unseen."""
    from antenna_es.core.pacing import LateTicks, late_share
    lt = LateTicks(P)
    for k in [5, 6, 7, 9, 10, 13]:                     # k / 500 s: slots 8, 11 and 12 had no tick
        lt.tick(k * P)
    assert (lt.ticks, lt.late, lt.missed) == (6, 0, 3) and lt.max_lateness < 1e-12
    lt.tick(14 * P + 0.0012)                           # a wall-clock timer 1.2 ms behind its slot
    assert (lt.late, lt.missed) == (1, 3)
    assert late_share(lt.late, lt.missed, lt.slots) == pytest.approx(4 / 10)
    assert late_share(0, 0, 0) == 0.0


def test_realtime_schedule_wall_at_inverts_due():
    from antenna_es.core.pacing import RealtimeSchedule
    pace = RealtimeSchedule(rtf=2.0, period=0.01)
    pace.restart(wall=100.0, t=3.0)
    assert pace.wall_at(3.5) == pytest.approx(100.25) and pace.due(pace.wall_at(3.5)) == pytest.approx(3.5)
