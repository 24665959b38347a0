"""plant_simulator's realtime loop without ROS: wall-clock pacing, held torques, late periods.

:class:`RealtimeLoop` steps a :class:`~antenna_es.core.simulator.PlantSimulation`
on the wall clock (:class:`~antenna_es.core.pacing.RealtimeSchedule`).  Each
command is booked at the simulated time its arrival maps to on the plant's
clock, so a period integrated late, or several integrated back to back, use the
torque that was really in force over each part of them
(:class:`~antenna_es.core.hold.HeldTorque`).  It counts the periods stepped
later than :data:`~antenna_es.core.pacing.LATE_FRACTION` of a period after they
were due, and the periods a schedule reset left unsimulated.  Wall times are s
on one monotonic clock.
"""
from __future__ import annotations

import math
from typing import Any, Callable

from antenna_es.core.hold import HeldTorque
from antenna_es.core.pacing import LATE_FRACTION, LATE_WARN_SHARE, RealtimeSchedule, late_share
from antenna_es.core.simulator import PlantSimulation

__all__ = ['RealtimeLoop']


class RealtimeLoop:
    """The realtime stepping of ``sim`` at ``rtf`` simulated seconds per wall second (see the module text)."""

    def __init__(self, sim: PlantSimulation, rtf: float) -> None:
        self.sim = sim
        self.schedule = RealtimeSchedule(rtf, 1.0 / sim.rate_hz)
        self.held = HeldTorque(sim.torque)
        #: a period stepped more than this after it was due (wall s) is late
        self.late_after = LATE_FRACTION * self.schedule.period / self.schedule.rtf
        self.periods = self.late = self.skipped = 0
        self.max_lateness = 0.0
        self._mark = (0, 0, 0)               # (periods, late, skipped) at the last status
        #: the loop's scheduling in words (set by the node that runs it; diagnostics)
        self.scheduling = 'normal'

    def restart(self, wall: float) -> None:
        """Pace from the current sample at ``wall`` (start, after a pause); commands that arrived
        meanwhile take effect now."""
        self.schedule.restart(wall, self.sim.t)
        self.held.collapse(self.sim.t)

    def command(self, wall: float, tau1: float, tau2: float) -> bool:
        """A command that arrived at ``wall``: in force from the simulated time due then; False
        (nothing booked) unless both torques are finite."""
        if not (math.isfinite(tau1) and math.isfinite(tau2)):
            return False
        self.held.arrive(max(self.schedule.due(wall), self.sim.t), tau1, tau2)
        return True

    def due(self, wall: float) -> int:
        """Periods to step now (at most the schedule's catch-up)."""
        return self.schedule.steps(wall, self.sim.t)

    def step(self, wall: float) -> None:
        """Step one period at ``wall`` with the torques in force over it; count it if it is late."""
        self.sim.step_held(self.held)
        lateness = wall - self.schedule.wall_at(self.sim.t)
        self.periods += 1
        if lateness > self.late_after:
            self.late += 1
        self.max_lateness = max(self.max_lateness, lateness)

    def advance(self, clock: Callable[[], float], after_step: Callable[[], None], last: int | None = None,
                warn: Callable[[str], None] | None = None) -> None:
        """Step the periods due at ``clock()`` (:meth:`step`), calling ``after_step()`` after each but the
        one that reaches sample ``last`` (None: no end); then :meth:`behind`.  ``warn(text)`` is told the
        first time the schedule restarts."""
        for _ in range(self.due(clock())):
            self.step(clock())
            if last is not None and self.sim.k >= last:
                break
            after_step()
        lag = self.behind(clock())
        if lag is not None and self.schedule.resets == 1 and warn is not None:
            warn(f'cannot keep real_time_factor {self.schedule.rtf:g}: {lag * 1e3:.1f} ms behind; simulated time '
                 f'falls behind the wall clock (schedule reset, no burst stepping; counted in periods_skipped)')

    def behind(self, wall: float) -> float | None:
        """After stepping: the lag (simulated s) when the schedule restarted because the plant fell
        too far behind, else None; the periods it left unsimulated are counted."""
        lag = self.schedule.behind(wall, self.sim.t)
        if lag is not None:
            self.skipped += int(lag / self.schedule.period)
            self.held.collapse(self.sim.t)
        return lag

    def wait(self, wall: float) -> float:
        """Wall seconds until the next period is due."""
        return self.schedule.wait(wall, self.sim.t)

    def status(self) -> tuple[str | None, dict[str, Any]]:
        """``(warning or None, diagnostics values)``: the warning when more than
        :data:`~antenna_es.core.pacing.LATE_WARN_SHARE` of the periods since the last call ran late or
        were skipped."""
        periods, late, skipped = (self.periods - self._mark[0], self.late - self._mark[1],
                                  self.skipped - self._mark[2])
        self._mark = (self.periods, self.late, self.skipped)
        share = late_share(late, skipped, periods + skipped)
        values = {'scheduling': self.scheduling, 'periods_late': self.late, 'periods_skipped': self.skipped,
                  'schedule_resets': self.schedule.resets, 'late_threshold_s': f'{self.late_after:.6f}',
                  'lateness_max_s': f'{self.max_lateness:.6f}'}
        warning = None
        if share > LATE_WARN_SHARE:
            warning = (f'{late + skipped} of the last {periods + skipped} periods late (> '
                       f'{self.late_after * 1e3:.3g} ms) or skipped ({share:.1%}): the plant is not keeping real '
                       f'time (scheduling, CPU placement: docs/gimbal.md)')
        return warning, values
