"""The torque a realtime plant held over each stretch of simulated time.

On a gimbal a command acts from the moment it arrives until the next one.  A
simulated plant that integrates a period only once the period is over (or
several periods at once after a late wake-up) must therefore not use the
latest command for all of it: :class:`HeldTorque` keeps the commands with the
simulated time each took effect at (its arrival, on the plant's clock) and
hands out the torque in force over any interval, split where it changed.
"""
from __future__ import annotations

from collections import deque

__all__ = ['MERGE', 'HeldTorque']

#: s; a piece of torque shorter than this is not integrated on its own (the next torque starts earlier)
MERGE = 1e-9


class HeldTorque:
    """Torque commands stamped with the simulated time they took effect; the torque in force is
    :attr:`torque` until the next pending command's time.  Times are s of simulated time."""

    def __init__(self, torque: tuple[float, float] = (0.0, 0.0)) -> None:
        self.torque = (float(torque[0]), float(torque[1]))
        self.t = 0.0                         # handed out up to here (see pieces)
        self._pending: deque[tuple[float, tuple[float, float]]] = deque()

    @property
    def pending(self) -> int:
        """Commands that arrived but are not in force yet."""
        return len(self._pending)

    def arrive(self, t: float, tau1: float, tau2: float) -> float:
        """A command in force from simulated time ``t`` on; returns the time it was booked at: never
        before a command that arrived earlier, nor before the time already handed out."""
        at = max(float(t), self.t, self._pending[-1][0] if self._pending else self.t)
        self._pending.append((at, (float(tau1), float(tau2))))
        return at

    def quiet(self, t1: float) -> bool:
        """Whether the torque in force stays so until ``t1`` (no command takes effect before it)."""
        return not self._pending or self._pending[0][0] >= t1 - MERGE

    def pieces(self, t0: float, t1: float) -> list[tuple[float, tuple[float, float]]]:
        """``[(duration s, (τ1, τ2)), ...]`` covering ``[t0, t1]`` in order: the torque in force over each
        part.  The commands that took effect by ``t1`` are consumed (:attr:`torque` is the last)."""
        out: list[tuple[float, tuple[float, float]]] = []
        start = t0
        pending = self._pending
        while pending and pending[0][0] < t1 - MERGE:
            at, tau = pending.popleft()
            if at > start + MERGE:
                out.append((at - start, self.torque))
                start = at
            self.torque = tau
        out.append((t1 - start, self.torque))
        self.t = max(self.t, t1)
        return out

    def collapse(self, t: float) -> None:
        """Commands booked after ``t`` take effect at ``t``: the plant's simulated time restarts there
        (a pause, a schedule reset), so the wall time they arrived in was never simulated; of those,
        only the last one is still in force at ``t``."""
        pending = self._pending
        late = [tau for at, tau in pending if at > t]
        if not late:
            return
        while pending and pending[-1][0] > t:
            pending.pop()
        pending.append((t, late[-1]))
