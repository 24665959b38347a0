"""Fixed-rate tick scheduling on a wall clock (es_controller's paced loop and the bench's witness).

Ticks sit on a grid ``t0 + k·period``.  A tick that ran late keeps the grid; one
that ran into a later slot drops the slots it overran, as a hardware control
loop does (ros2_control's controller manager resets its schedule on an
overrun).  Sending the dropped ticks back to back would only publish
duplicates of one reading.  :class:`LateTicks` counts the ticks that ran late
and the slots that had none, for the diagnostics.
"""
from __future__ import annotations

import math

#: a tick (or plant period) that runs more than this share of a period after its slot is late
LATE_FRACTION = 0.5
#: a share of late or missed slots above this between two statuses is a warning: a dither torque
#: held for the wrong time acts on the dish at first order (docs/gimbal.md, "Late ticks")
LATE_WARN_SHARE = 0.01


def next_slot(slot: float, now: float, period: float) -> tuple[float, int]:
    """The slot after ``slot`` (the tick just run) that is still ahead of ``now``, and how many
    slots were dropped to reach it."""
    nxt = slot + period
    if now < nxt:
        return nxt, 0
    missed = int((now - nxt) / period) + 1
    return nxt + missed * period, missed


class LateTicks:
    """How late a fixed-rate loop's ticks ran against their slots (times in s on one clock).

    ``late``: ticks that ran more than ``threshold`` (default :data:`LATE_FRACTION` of a period)
    after their slot; ``missed``: slots that had no tick (dropped after an overrun, skipped by a
    timer).  A tick's slot is given (the paced loop knows it) or taken from the grid of the
    first tick's (a timer: ticks then count as late from how far they ran behind the first).
    """

    def __init__(self, period: float, threshold: float | None = None) -> None:
        self.period = float(period)
        self.threshold = LATE_FRACTION * self.period if threshold is None else float(threshold)
        self.ticks = self.late = self.missed = 0
        self.max_lateness = 0.0
        self._anchor: float | None = None
        self._last: int | None = None        # slot number of the last tick

    def tick(self, t: float, slot: float | None = None) -> float:
        """A tick that ran at ``t`` for ``slot`` (None: the grid's slot at or before ``t``); its lateness."""
        if self._anchor is None:
            self._anchor = t if slot is None else slot
        n = (math.floor((t - self._anchor) / self.period + 1e-6) if slot is None
             else round((slot - self._anchor) / self.period))
        slot = self._anchor + n * self.period
        if self._last is not None and n > self._last + 1:
            self.missed += n - self._last - 1
        self._last = n if self._last is None else max(n, self._last)
        lateness = max(0.0, t - slot)
        self.ticks += 1
        if lateness > self.threshold:
            self.late += 1
        self.max_lateness = max(self.max_lateness, lateness)
        return lateness

    @property
    def slots(self) -> int:
        """Slots so far: ticks and missed ones."""
        return self.ticks + self.missed


def late_share(late: int, missed: int, slots: int) -> float:
    """Share of ``slots`` that ran late or had no tick (0 with no slots)."""
    return (late + missed) / slots if slots > 0 else 0.0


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

    def wall_at(self, t: float) -> float:
        """Wall time at which simulated time ``t`` is due (the inverse of :meth:`due`)."""
        return self._wall0 + (t - self._sim0) / self.rtf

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
