"""Safety layer between the ES law and the actuators (pure; the node wires it).

Order per control period (``Supervisor.command``):

1. **Enable / watchdog.**  Disabled, or no fresh finite sample within
   ``power_timeout`` s: the output is exactly zero (at once: no rate limit
   applies to a safety stop).
2. **Resume ramp.**  After the stream returns (or on enable) the law's torque
   is scaled by ``min(1, (t − t_resume) / resume_ramp_s)``: the dither amplitude
   ramps up, no torque jump.
3. **Saturation** ``|τi| ≤ max_torque[i]`` and an optional **rate limit**
   ``|τi(k) − τi(k−1)| ≤ max_torque_rate[i] · Δt``.
4. **Soft joint limits** (optional, from encoder angles, *never* used by the
   law): beyond a limit, torque that pushes further out is zeroed.  Joint
   states older than ``joint_state_timeout`` disable the check (reported), not
   the controller.

Samples are screened by :meth:`Supervisor.accept_sample`: NaN, ±inf and
``|p| > max_abs_power`` are dropped and counted, never reaching the law.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np

from antenna_es.errors import ConfigError

INF2 = (np.inf, np.inf)


def _pair(name: str, value, positive: bool = True) -> tuple[float, float]:
    arr = np.broadcast_to(np.asarray(value, dtype=float), (2,))
    if np.any(np.isnan(arr)) or (positive and np.any(arr <= 0)):
        raise ConfigError(f'{name} must be two numbers {"> 0 " if positive else ""}(inf for none), got {value!r}')
    return float(arr[0]), float(arr[1])


@dataclass(frozen=True)
class SafetyParams:
    max_torque: tuple[float, float] = INF2           # N·m
    max_torque_rate: tuple[float, float] = INF2      # N·m/s
    power_timeout: float = 0.1                       # s
    resume_ramp_s: float = 1.0                       # s (0: no ramp)
    max_abs_power: float = 1e6                       # |p| above this is absurd
    soft_limit_lower: tuple[float, float] = (-np.inf, -np.inf)   # rad
    soft_limit_upper: tuple[float, float] = INF2                 # rad
    joint_state_timeout: float = 0.5                 # s

    def __post_init__(self) -> None:
        object.__setattr__(self, 'max_torque', _pair('max_torque', self.max_torque))
        object.__setattr__(self, 'max_torque_rate', _pair('max_torque_rate', self.max_torque_rate))
        lo = _pair('soft_limit_lower', self.soft_limit_lower, positive=False)
        hi = _pair('soft_limit_upper', self.soft_limit_upper, positive=False)
        if lo[0] >= hi[0] or lo[1] >= hi[1]:
            raise ConfigError(f'soft_limit_lower {lo} must be below soft_limit_upper {hi}')
        object.__setattr__(self, 'soft_limit_lower', lo)
        object.__setattr__(self, 'soft_limit_upper', hi)
        for name in ('power_timeout', 'joint_state_timeout', 'max_abs_power'):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ConfigError(f'{name} must be a finite number > 0, got {v!r}')
        if not (np.isfinite(self.resume_ramp_s) and self.resume_ramp_s >= 0):
            raise ConfigError(f'resume_ramp_s must be a finite number >= 0, got {self.resume_ramp_s!r}')

    @functools.cached_property              # frozen: computed once (the supervisor asks every period)
    def has_soft_limits(self) -> bool:
        return bool(np.any(np.isfinite(self.soft_limit_lower)) or np.any(np.isfinite(self.soft_limit_upper)))

    @functools.cached_property
    def has_torque_limit(self) -> bool:
        return math.isfinite(self.max_torque[0]) or math.isfinite(self.max_torque[1])

    @functools.cached_property
    def has_rate_limit(self) -> bool:
        return math.isfinite(self.max_torque_rate[0]) or math.isfinite(self.max_torque_rate[1])


@dataclass
class SafetyStatus:
    """What the last :meth:`Supervisor.command` did (for logs and diagnostics)."""

    enabled: bool = True
    stale: bool = True
    ramp: float = 0.0
    saturating: bool = False
    rate_limited: bool = False
    limit_active: bool = False
    limits_checked: bool = False
    samples_dropped: int = 0
    stale_events: int = 0
    flags: list[str] = field(default_factory=list)


class Supervisor:
    """Explicit-state safety filter; times in s on the controller's clock."""

    def __init__(self, params: SafetyParams | None = None, enabled: bool = True) -> None:
        self.params = params or SafetyParams()
        self.status = SafetyStatus(enabled=enabled)
        self._t_sample: float | None = None
        self._t_resume: float | None = None
        self._last_tau = (0.0, 0.0)
        self._t_last: float | None = None
        self._joint_pos: np.ndarray | None = None
        self._t_joint: float | None = None

    # -- inputs --------------------------------------------------------------
    def accept_sample(self, t: float, p: float) -> bool:
        """Screen a power sample; True if it may reach the law (and refreshes the watchdog)."""
        if not math.isfinite(p) or abs(p) > self.params.max_abs_power:
            self.status.samples_dropped += 1
            return False
        self._t_sample = t
        return True

    def joint_state(self, t: float, position) -> None:
        pos = np.asarray(position, dtype=float)
        if pos.shape[-1:] == (2,) and np.all(np.isfinite(pos)):
            self._joint_pos, self._t_joint = pos[..., :2].copy(), t

    @property
    def joint_state_time(self) -> float | None:
        """Time of the last valid joint state (None before the first)."""
        return self._t_joint

    def set_enabled(self, enabled: bool, t: float | None = None) -> None:
        if enabled and not self.status.enabled:
            self._t_resume = t
        self.status.enabled = bool(enabled)

    def is_stale(self, t: float) -> bool:
        return self._t_sample is None or (t - self._t_sample) > self.params.power_timeout

    # -- the filter ----------------------------------------------------------
    def command(self, t: float, tau_law) -> np.ndarray:
        """The torque to publish at ``t`` given the law's torque ``tau_law`` (2,), as an array."""
        return np.array(self.command_pair(t, tau_law))

    def command_pair(self, t: float, tau_law) -> tuple[float, float]:
        """:meth:`command` as two floats ``(τ1, τ2)`` (the node's per-period path).

        Plain float arithmetic over the two joints: this runs once per control
        period in the node, where numpy's per-call overhead on 2-vectors would
        dominate.
        """
        prm, st = self.params, self.status
        flags: list[str] = []
        st.flags = flags
        stale = self.is_stale(t)
        if stale and not st.stale:
            st.stale_events += 1
        if not stale and st.stale:
            self._t_resume = t                         # the stream (re)started: ramp from zero
        st.stale = stale
        dt = 0.0 if self._t_last is None else max(0.0, t - self._t_last)
        self._t_last = t
        if not st.enabled or stale:
            st.ramp = 0.0
            st.saturating = st.rate_limited = st.limit_active = False
            flags.append('disabled' if not st.enabled else 'stale')
            self._last_tau = (0.0, 0.0)
            return 0.0, 0.0
        if self._t_resume is None or prm.resume_ramp_s == 0:
            ramp = 1.0
        else:
            ramp = float(min(1.0, max(0.0, (t - self._t_resume) / prm.resume_ramp_s)))
        st.ramp = ramp
        t1, t2 = ramp * float(tau_law[0]), ramp * float(tau_law[1])
        st.saturating = False                          # (no limits set: the usual lockstep case, skipped)
        if prm.has_torque_limit:
            m1, m2 = prm.max_torque
            st.saturating = abs(t1) > m1 or abs(t2) > m2
            t1, t2 = min(max(t1, -m1), m1), min(max(t2, -m2), m2)
        st.rate_limited = False
        if prm.has_rate_limit:                         # from the last output: no jump at start either
            r1, r2 = prm.max_torque_rate
            l1, l2 = self._last_tau
            s1, s2 = r1 * dt, r2 * dt
            d1, d2 = min(max(t1 - l1, -s1), s1), min(max(t2 - l2, -s2), s2)
            st.rate_limited = d1 != t1 - l1 or d2 != t2 - l2
            t1, t2 = l1 + d1, l2 + d2
        st.limit_active = False
        st.limits_checked = False
        if prm.has_soft_limits:
            fresh = self._t_joint is not None and (t - self._t_joint) <= prm.joint_state_timeout
            st.limits_checked = fresh
            if not fresh:
                flags.append('joint_states_stale')
            else:
                p1, p2 = float(self._joint_pos[0]), float(self._joint_pos[1])
                (lo1, lo2), (hi1, hi2) = prm.soft_limit_lower, prm.soft_limit_upper
                out1 = (p1 >= hi1 and t1 > 0) or (p1 <= lo1 and t1 < 0)
                out2 = (p2 >= hi2 and t2 > 0) or (p2 <= lo2 and t2 < 0)
                st.limit_active = out1 or out2
                t1 = 0.0 if out1 else t1
                t2 = 0.0 if out2 else t2
        if st.saturating:
            flags.append('saturating')
        if st.rate_limited:
            flags.append('rate_limited')
        if st.limit_active:
            flags.append('soft_limit')
        self._last_tau = (t1, t2)
        return t1, t2

