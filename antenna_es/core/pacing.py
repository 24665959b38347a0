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


class RealtimeSchedule:
    """Simulated time paced by a wall clock times ``rtf``, for a plant stepping in periods of ``period`` s.

    :meth:`steps` says how many periods are due now: at most ``catch_up`` back to back after a late
    wake-up (a gimbal never "bursts": one torque held for many periods is not what was commanded);
    further behind than ``lag_reset`` periods, the schedule restarts from the current sample
    (simulated time falls behind the wall clock; counted in ``resets``).
    """

    def __init__(self, rtf: float, period: float, catch_up: int = 2, lag_reset: int = 2) -> None:
        self.rtf, self.period = float(rtf), float(period)
        self.catch_up, self.lag_reset = int(catch_up), int(lag_reset)
        self.resets = 0
        self._wall0 = self._sim0 = 0.0

    def restart(self, wall: float, t: float) -> None:
        """Pace from simulated time ``t`` at wall time ``wall`` on (start, after a pause, after a lag)."""
        self._wall0, self._sim0 = wall, t

    def due(self, wall: float) -> float:
        """Simulated time due at wall time ``wall``."""
        return self._sim0 + self.rtf * (wall - self._wall0)

    def steps(self, wall: float, t: float) -> int:
        """Periods to step now from simulated time ``t``."""
        return max(0, min(self.catch_up, int((self.due(wall) - t) / self.period + 1e-9)))

    def behind(self, wall: float, t: float) -> float | None:
        """After stepping: how far (s) simulated time ``t`` lags the schedule, when that is beyond
        ``lag_reset`` periods (the schedule then restarts from ``t``); else None."""
        lag = self.due(wall) - t
        if lag <= self.lag_reset * self.period:
            return None
        self.resets += 1
        self.restart(wall, t)
        return lag

    def wait(self, wall: float, t: float) -> float:
        """Wall seconds until the period after ``t`` is due (0 if it is)."""
        return max(0.0, (t + self.period - self.due(wall)) / self.rtf)
