"""Fixed-rate tick scheduling on a wall clock (es_controller's paced loop and the bench's witness).

Ticks sit on a grid ``t0 + k·period``.  A tick that ran late keeps the grid; one
that ran into a later slot drops the slots it overran, as a hardware control
loop does (ros2_control's controller manager resets its schedule on an
overrun).  Sending the dropped ticks back to back would only publish
duplicates of one reading.
"""
from __future__ import annotations


def next_slot(slot: float, now: float, period: float) -> tuple[float, int]:
    """The slot after ``slot`` (the tick just run) that is still ahead of ``now``, and how many
    slots were dropped to reach it."""
    nxt = slot + period
    if now < nxt:
        return nxt, 0
    missed = int((now - nxt) / period) + 1
    return nxt + missed * period, missed
