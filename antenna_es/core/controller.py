"""The controller node's logic without ROS: the ES law behind the safety supervisor, and what it reports.

:class:`Controller` takes power samples (:meth:`Controller.receive`), gives
the command of a control period (:meth:`Controller.command`), and keeps the
counts, episodes (watchdog, h <= 0, soft limits unchecked), tick times and
sample ages that ``es_controller`` logs and publishes on ``/diagnostics``.
With pointing modes (``modes``: a :class:`~antenna_es.core.modes.ModeManager`
from :func:`antenna_es.core.pointing.build_modes`) the manager drives the law
and the encoder servo (:meth:`Controller.joint_state` gives it the encoders).
Times are in s on the controller's clock (the law's time ``k / rate_hz`` in
lockstep); ``wall`` arguments are ``time.perf_counter()`` readings.
"""
from __future__ import annotations

import math
from collections import deque
from typing import Any

import numpy as np

from antenna_es.core.es_law import ESController
from antenna_es.core.input_monitor import InputMonitor, assess_input, dither_period
from antenna_es.core.modes import ModeManager
from antenna_es.core.pacing import LATE_WARN_SHARE, LateTicks, late_share
from antenna_es.core.pointing import ENCODER_MODES
from antenna_es.core.safety import Supervisor
from antenna_es.core.timing import rate_stats, recent

#: diagnostic levels (the values of diagnostic_msgs/DiagnosticStatus)
OK, WARN, ERROR = 0, 1, 2
#: tick times and sample ages kept for the statistics (a minute at 500 Hz)
HISTORY = 30000
#: a limit that shapes more than this share of the commands between two statuses is worth a warning
SHAPED = 0.5
_ZERO = (0.0, 0.0)


class Controller:
    """ES law + supervisor for one power stream (``lockstep``: every sample is answered at its law
    time; else a fixed-rate tick answers the latest sample)."""

    def __init__(self, law: ESController, safety: Supervisor, rate_hz: float, lockstep: bool,
                 power_topic: str = '/received_power', modes: ModeManager | None = None) -> None:
        self.law = law
        self.modes = modes
        self.theta: tuple[float, float] | None = None       # encoder angles and rates (modes), rad, rad/s
        self.theta_dot: tuple[float, float] = _ZERO
        self.joint_time: float | None = None
        self.mode_since: float | None = None                 # when the current mode began, s
        self.mode_events: list[tuple[str, str]] = []         # (level, text) log lines of mode switches
        self._n_events = 0
        self._mode_seen = ''
        self._t_wait: float | None = None
        self.encoders_missing = False          # episode: a mode needs /joint_states and none are fresh
        self._t_last: float | None = None
        law.warm_up()                       # the compiled law, loaded before the first sample
        self.safety = safety
        self.rate_hz = float(rate_hz)
        self.lockstep = lockstep
        self.power_topic = power_topic
        if lockstep:               # the stream's first sample is not a resume (no ramp): the paper run stays exact
            safety.status.stale = False
        self.samples = 0                    # power samples received
        self.commands = 0
        self.power: float | None = None     # latest valid (screened) sample
        self.power_time: float | None = None
        self.power_wall: float | None = None
        self.tick_times: deque[float] = deque(maxlen=HISTORY)
        self.sample_ages: deque[float] = deque(maxlen=HISTORY)
        self.input = InputMonitor(HISTORY)  # new reports: rate, jitter, age (stamped input)
        self.max_delay_over_epsilon = math.inf   # the predicted delay limit δc (core.latency); inf: unchecked
        self.lateness = LateTicks(1.0 / self.rate_hz)      # timer ticks against their slots
        self.stale = False                  # watchdog episode (reported once each)
        self.h_invalid = False              # h = p0 - p <= 0 on the last law step
        self._h_note: bool | None = None
        self.limits_unchecked = False
        self._t_first: float | None = None
        self.counts = {'saturating': 0, 'rate_limited': 0, 'soft_limit': 0}
        self._diag_counts = dict(self.counts)
        self._diag_dropped = 0
        self._diag_commands = 0
        self._diag_late = (0, 0, 0)         # (late, missed, slots) at the last status

    # -- per sample and period -------------------------------------------------
    def receive(self, t: float, p: float, wall: float, stamp: float | None = None) -> str | None:
        """Screen power sample ``p`` received at ``t`` (measured at ``stamp`` when the input is stamped,
        same clock); the reason when it was dropped, else None."""
        self.samples += 1
        self.input.arrived(t, stamp)
        if self.safety.accept_sample(t, p):
            self.power, self.power_time, self.power_wall = p, t, wall
            return None
        return (f'{self.power_topic}: dropped power sample {p!r} (non-finite or |p| > max_abs_power '
                f'{self.safety.params.max_abs_power:g}); {self.safety.status.samples_dropped} dropped so far')

    def joint_state(self, t: float, position, velocity) -> None:
        """Encoder angles and rates (rad, rad/s) received at ``t``: the soft limits' and the modes'.
        A non-finite angle is refused; a missing rate counts as 0."""
        self.safety.joint_state(t, position)
        if self.modes is not None and all(map(math.isfinite, position)):
            self.theta = (float(position[0]), float(position[1]))
            self.theta_dot = tuple(float(v) if math.isfinite(v) else 0.0 for v in velocity)
            self.joint_time = t

    def command(self, t: float) -> tuple[float, float]:
        """The torque of the period at ``t``: the law's (or the modes') through the supervisor (zero when
        disabled or stale; the dither phase runs on either way)."""
        sup, law = self.safety, self.law
        self._t_last = t
        if sup.status.enabled and self.power is not None and not sup.is_stale(t) and not self._modes_wait(t):
            before = law.invalid_samples - law.lost_samples     # (a sample below p_min is the gate's, not h <= 0)
            if self.modes is None:
                tau_law = law.step_one(t, self.power)
            else:
                tau_law = self._mode_step(t)
            self._h_note = law.invalid_samples - law.lost_samples > before
        else:
            law.advance_to(t)
            tau_law = _ZERO
        return sup.command_pair(t, tau_law)

    def _modes_wait(self, t: float) -> bool:
        """Whether the modes hold off their start: a start mode that follows the encoders waits for the
        first joint state, for joint_state_timeout at most (then it starts without, see ModeManager)."""
        m = self.modes
        if m is None or m.mode or self.theta is not None or m.params.start_mode not in ENCODER_MODES:
            return False
        if self._t_wait is None:
            self._t_wait = t
        return t - self._t_wait <= self.safety.params.joint_state_timeout

    def _encoders(self, t: float):
        """The encoder angles and rates if fresher than joint_state_timeout, else (None, None)."""
        if self.joint_time is None or t - self.joint_time > self.safety.params.joint_state_timeout:
            return None, None
        return self.theta, self.theta_dot

    def _mode_step(self, t: float) -> tuple[float, float]:
        tau = self.modes.step(t, self.power, *self._encoders(t))
        self._note_modes()
        return tau

    def request_mode(self, mode: str, t: float) -> str | None:
        """A commanded mode switch (``~/search`` ...): the reason when it cannot be, else None."""
        if self.modes is None:
            return 'pointing modes are off (modes.enabled false)'
        why = self.modes.request(mode, t, self._encoders(t)[0])
        self._note_modes()
        return why

    def _note_modes(self) -> None:
        """Log lines and mode_since for the manager's new events."""
        events = self.modes.events
        for when, mode, why in events[self._n_events:]:
            self.mode_events.append(('info', f'mode {mode}: {why} (t {when:.3f} s)'))
            if mode != self._mode_seen:
                self._mode_seen, self.mode_since = mode, when
        self._n_events = len(events)

    def sent(self, t: float, wall: float) -> list[tuple[str, str]]:
        """Book the command of :meth:`command` (``t``) as published at ``wall``; the ``(level, text)`` log
        lines of the episodes that began or ended with it."""
        events: list[tuple[str, str]] = []
        if self._h_note is not None:
            self._note_h(self._h_note, events)
            self._h_note = None
        self._note_safety(t, events)
        if self.modes is not None:
            self._note_encoders(t, events)
        self.commands += 1
        if self.power_wall is not None and not self.stale and self.safety.status.enabled:
            self.sample_ages.append(wall - self.power_wall)
        return events

    def tick(self, stamp: float, slot: float | None = None) -> None:
        """A timer tick at ``stamp`` (the clock the rate is measured on) for ``slot`` on that clock
        (None: a timer's, on the grid of the first tick)."""
        self.tick_times.append(stamp)
        self.lateness.tick(stamp, slot)

    @property
    def overruns(self) -> int:
        """Slots that had no tick: dropped after a tick ran into a later slot, or skipped by a timer."""
        return self.lateness.missed

    def state(self) -> tuple[float, float, float, float]:
        """``(h, φ, u1, u2)`` for ``~/state`` (h NaN before the first valid sample)."""
        h = self.law.params.p0 - self.power if self.power is not None else math.nan
        u1, u2 = self.law.dither_one()
        return h, self.law.phase, u1, u2

    def refuse_law(self, es, max_delay_over_epsilon: float | None = None) -> str | None:
        """Why the law ``es`` (ESParams) would be predicted unstable on the input measured so far (with
        that delay limit; None: the current one), or None."""
        inp = self.input.stats(1000)
        if inp is None:
            return None
        limit = self.max_delay_over_epsilon if max_delay_over_epsilon is None else max_delay_over_epsilon
        errors = [text for level, text in assess_input(es, inp, self.rate_hz, limit) if level == ERROR]
        return '; '.join(errors) or None

    # -- episodes ----------------------------------------------------------------
    def _note_h(self, invalid: bool, events: list[tuple[str, str]]) -> None:
        if invalid == self.h_invalid:
            return
        self.h_invalid = invalid
        p0 = self.law.params.p0
        if invalid:
            events.append(('warning', f'h = p0 - p = {p0 - self.power:.6g} <= 0 (p0 {p0:g} is not above the '
                                      f'measured power {self.power:g}): the ES law needs h > 0; zero torque until '
                                      f'it is (raise p0)'))
        else:
            events.append(('info', f'h = p0 - p = {p0 - self.power:.6g} > 0 again: ES law resumed'))

    def _note_safety(self, t: float, events: list[tuple[str, str]]) -> None:
        st, prm = self.safety.status, self.safety.params
        for flag in self.counts:
            if flag in st.flags:
                self.counts[flag] += 1
        stale = st.stale and self.power is not None
        if stale != self.stale:
            self.stale = stale
            if stale:
                events.append(('warning', f'watchdog: no valid power sample on {self.power_topic} for '
                                          f'{t - self.power_time:.3f} s (> power_timeout {prm.power_timeout:g} s): '
                                          f'zero torque'))
            else:
                events.append(('info', f'power samples back: torque ramps up over resume_ramp_s '
                                       f'{prm.resume_ramp_s:g} s'))
        unchecked = prm.has_soft_limits and (
            'joint_states_stale' in st.flags or (self.limits_unchecked and not st.limits_checked))
        if self._t_first is None:
            self._t_first = t
        if unchecked and self.safety.joint_state_time is None and t - self._t_first <= prm.joint_state_timeout:
            unchecked = False                  # start-up grace: the first joint states may still be on their way
        if unchecked != self.limits_unchecked:
            self.limits_unchecked = unchecked
            if unchecked:
                events.append(('warning', f'soft limits not checked: no joint states within joint_state_timeout '
                                          f'{prm.joint_state_timeout:g} s (the controller runs on)'))
            else:
                events.append(('info', 'joint states back: soft limits checked again'))

    def _needs_encoders(self) -> str | None:
        """The mode that needs the encoders now and has none fresh, or None."""
        m, prm = self.modes, self.modes.params
        if self._encoders(self._t_last)[0] is not None:
            return None
        if m.mode in ENCODER_MODES:
            return m.mode
        uses = [prm.start_mode] if prm.start_mode in ENCODER_MODES else []
        if prm.loss_policy == 'program' or prm.loss_policy == 'search' or math.isfinite(prm.search_after_s):
            uses.append('PROGRAM' if prm.loss_policy == 'program' else 'SEARCH')
        return ' and '.join(dict.fromkeys(uses)) if uses and self.theta is None else None

    def _note_encoders(self, t: float, events: list[tuple[str, str]]) -> None:
        events.extend(self.mode_events)
        self.mode_events.clear()
        missing = self._needs_encoders() if not self._modes_wait(t) else None
        if (missing is not None) != self.encoders_missing:
            self.encoders_missing = missing is not None
            if missing:
                events.append(('warning', f'mode {missing} needs the encoders: no joint state on /joint_states '
                                          f'within joint_state_timeout {self.safety.params.joint_state_timeout:g} s '
                                          f'(the drive must publish them; see docs/gimbal.md)'))
            else:
                events.append(('info', 'joint states arrive: the encoder modes run'))

    # -- statistics and diagnostics ------------------------------------------------
    def rate_stats(self, last: int | None = None) -> dict[str, float] | None:
        """Achieved tick rate and |period − nominal| (mean, p99) over the ``last`` ticks (None: all kept)."""
        if self.lockstep or len(self.tick_times) < 3:
            return None
        s = rate_stats(recent(self.tick_times, last), self.rate_hz)
        return {'rate_hz': s['mean_rate_hz'], 'jitter_mean_s': s['period_mean_error'],
                'jitter_p99_s': s['period_p99_error']}

    def latency_stats(self, last: int | None = None) -> dict[str, float] | None:
        """Age of the power sample each of the ``last`` commands answered (receive → publish), p50/p99 s."""
        if len(self.sample_ages) < 3:
            return None
        ages = recent(self.sample_ages, last)
        return {'latency_p50_s': float(np.percentile(ages, 50)), 'latency_p99_s': float(np.percentile(ages, 99))}

    def status(self, window: int | None, realtime_clock: bool) -> tuple[int, str, dict[str, Any]]:
        """Level, message and keys over the last ``window`` ticks and commands (None: all kept); the
        episode counters (``saturating`` ...) are since the last call.  ``realtime_clock``: the ticks
        follow the wall clock, so an achieved rate off the setpoint is worth a warning."""
        st, prm = self.safety.status, self.safety.params
        since = {k: self.counts[k] - self._diag_counts[k] for k in self.counts}
        dropped_now = st.samples_dropped - self._diag_dropped
        commands_now = self.commands - self._diag_commands
        self._diag_counts, self._diag_dropped = dict(self.counts), st.samples_dropped
        self._diag_commands = self.commands
        lt = self.lateness
        since_late = [now - then for now, then in zip((lt.late, lt.missed, lt.slots), self._diag_late)]
        self._diag_late = (lt.late, lt.missed, lt.slots)
        if window is None:                  # the whole run's share (the final status)
            since_late = [lt.late, lt.missed, lt.slots]
        stats = self.rate_stats(window)
        values: dict[str, Any] = {
            'enabled': st.enabled, 'stale': self.stale, 'saturating': since['saturating'] > 0,
            'rate_limited': since['rate_limited'] > 0, 'soft_limit_active': since['soft_limit'] > 0,
            'soft_limits_checked': (not self.limits_unchecked) if prm.has_soft_limits else 'off',
            'h_invalid': self.h_invalid,
            'achieved_rate_hz': f'{stats["rate_hz"]:.2f}' if stats else 'n/a',
            'rate_setpoint_hz': self.rate_hz,
            'period_jitter_mean_s': f'{stats["jitter_mean_s"]:.6f}' if stats else 'n/a',
            'period_jitter_p99_s': f'{stats["jitter_p99_s"]:.6f}' if stats else 'n/a',
            'samples_received': self.samples, 'samples_dropped': st.samples_dropped,
            'commands_published': self.commands, 'overruns': self.overruns,
            'ticks_late': lt.late, 'late_threshold_s': f'{lt.threshold:.6f}',
            'tick_lateness_max_s': f'{lt.max_lateness:.6f}',
            'h_invalid_count': self.law.invalid_samples, 'saturated_count': self.counts['saturating'],
            'rate_limited_count': self.counts['rate_limited'], 'soft_limit_count': self.counts['soft_limit'],
            'watchdog_trips': st.stale_events, 'ramp': f'{st.ramp:.3f}', 'phase': f'{self.law.phase:.6f}',
        }
        lat = self.latency_stats(window)
        if lat:
            values.update({k: f'{v:.6f}' for k, v in lat.items()})
        errors, warns, notes = [], [], []
        inp = self.input.stats(window)
        if inp:
            es = self.law.params
            values.update({f'input_{k}': f'{v:.6f}' for k, v in inp.items()})
            values['samples_per_dither_period'] = f'{inp["rate_hz"] * dither_period(es):.2f}'
            for level, text in assess_input(es, inp, self.rate_hz, self.max_delay_over_epsilon):
                (errors if level == ERROR else warns).append(text)
        if self.stale:
            errors.append(f'watchdog: no valid power sample for > power_timeout {prm.power_timeout:g} s, zero torque')
        if not st.enabled:
            warns.append('disabled: zero torque (call ~/enable)')
        if self.samples == 0:
            warns.append(f'waiting for {self.power_topic}')
        elif self.power is None:
            warns.append(f'no valid sample yet on {self.power_topic}')
        if dropped_now:
            warns.append(f'{dropped_now} power samples dropped (non-finite or absurd)')
        if self.h_invalid and not self.stale and st.enabled:
            warns.append('h = p0 - p <= 0: zero torque (raise p0)')
        if self.limits_unchecked:
            warns.append('soft limits not checked: joint states stale')
        if self.modes is not None:
            m = self.modes
            values['mode'] = m.mode or 'starting'
            values['mode_since_s'] = (f'{self._t_last - self.mode_since:.3f}' if self.mode_since is not None
                                      and self._t_last is not None else 'n/a')
            if self.encoders_missing:
                warns.append(f'{self._needs_encoders()} needs /joint_states: none fresh')
        share = late_share(*since_late)
        if not self.lockstep and share > LATE_WARN_SHARE:
            warns.append(f'{since_late[0]} ticks late (> {lt.threshold * 1e3:.3g} ms) and {since_late[1]} missed of '
                         f'the last {since_late[2]} slots ({share:.1%})')
        if stats and realtime_clock and abs(stats['rate_hz'] - self.rate_hz) > 0.01 * self.rate_hz:
            warns.append(f'achieved rate {stats["rate_hz"]:.1f} Hz is off the {self.rate_hz:g} Hz setpoint by > 1 %')
        for key, text, limit in (('saturating', 'saturating', 'max_torque'),
                                 ('rate_limited', 'rate limited', 'max_torque_rate'),
                                 ('soft_limit', 'at a soft limit', 'soft limits')):
            if since[key] > SHAPED * commands_now:   # the limit, not the law, makes the torque: retune
                warns.append(f'{limit} shaped {since[key] / commands_now:.0%} of the last {commands_now} commands '
                             f'(the law is {text} most of the time)')
            elif since[key]:
                notes.append(text)
        level = ERROR if errors else WARN if warns else OK
        message = '; '.join(errors + warns + notes) or 'running'
        if not errors and not warns and notes:
            message = 'running (' + ', '.join(notes) + ')'
        return level, message, values
