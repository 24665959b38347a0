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
