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
