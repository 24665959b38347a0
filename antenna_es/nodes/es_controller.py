"""``es_controller``: the extremum-seeking law of eq. (control) as a ROS 2 node.

Subscribes to the received power only (``/received_power``, std_msgs/Float64;
never to joint states: no angle is measured), forms ``h = p0 − p`` and
publishes ``τ = (k/ε) u(φ) h`` as ``[τ1, τ2]`` on ``/effort_controller/commands``
(std_msgs/Float64MultiArray, what ros2_control's JointGroupEffortController
takes).  The law and its dither phase live in :class:`antenna_es.core.es_law.ESController`.

``trigger``:
  ``timer`` (default; realtime and hardware)  a fixed-rate timer on the node's
      clock (honours ``use_sim_time``): every tick advances the phase by the
      elapsed clock time and answers the latest power sample.
  ``sample`` (lockstep with plant_simulator)  every power sample k is answered
      at once with ``τ_k = ESController.step(k / rate_hz, p_k)``, k counting the
      samples received: the exact sequence of ``antenna_es.core.loop.simulate``.

``~/state`` (sensor_msgs/JointState, names = ``joints``): stamp = the
law's time, ``position = [h, φ]``, ``velocity = u(φ) = [u1, u2]``,
``effort = [τ1, τ2]`` (the published command).  Live parameters: k1, k2, epsilon
(phase continuous), p0, dither and every safety limit.  On SIGINT/SIGTERM it
publishes a zero command, then exits 0.

Safety (:class:`antenna_es.core.safety.Supervisor`; the node only wires it):
every power sample is screened (NaN, ±inf, ``|p| > max_abs_power``: dropped,
counted, never reaching the law); the law's torque passes the watchdog
(``power_timeout``: no fresh valid sample → exactly zero), the resume ramp
(``resume_ramp_s``), ``max_torque``, ``max_torque_rate`` and the optional soft
joint limits (``soft_limit_lower/upper`` from ``/joint_states``, subscribed
only when a limit is set; never used by the law).  ``~/enable``
(std_srvs/SetBool) switches the output; disabled = zero torque published at
the control rate (``start_enabled``).  h = p0 − p ≤ 0 → zero torque, one
warning, a diagnostic; the law resumes when h > 0.

Lockstep (``trigger:=sample``): the watchdog and the ramp run on the law's time
``k / rate_hz``, where a stream answered sample by sample is never stale, and
the first sample is not treated as a resume, so the defaults leave the paper
run bit-identical to ``core.loop.simulate``; a resume after ``power_timeout``
worth of dropped samples, or an enable, does ramp.  ``/diagnostics`` at 1 Hz.
"""
from __future__ import annotations

import math
import os
import sys
import time
from collections import deque
from itertools import islice
from typing import Any

from dataclasses import replace

import numpy as np
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import SetBool

from antenna_es.analysis.steptrace import TAKEN, StepTrace
from antenna_es.core.es_law import DITHERS, ESController, ESParams
from antenna_es.core.fastpath import plain_params, plain_sample
from antenna_es.core.loop import sample_time
from antenna_es.core.pacing import next_slot
from antenna_es.core.safety import SafetyParams, Supervisor
from antenna_es.nodes._common import (LOCKSTEP_SERVICE_PERIOD, SERVICE_PERIOD, drain, ParamNode, LOCKSTEP_QOS, Diagnostics, FastTake, Param, ParamSet, Stopper, WallRate,
                                      check_config, readers_short, run_node, service_executor,
                                      stamp_from_seconds)
from antenna_es.nodes.wire import pack_pair, raw_publisher, read_float64

_D = ESParams()
PARAMS = [
    Param('k1', _D.k1, 'ES gain of joint 1 (tilt, θ1)', 'N·m/(cost unit)', read_only=False, low=0.0),
    Param('k2', _D.k2, 'ES gain of joint 2 (azimuth, θ2)', 'N·m/(cost unit)', read_only=False, low=0.0),
    Param('epsilon', _D.epsilon, 'dither time scale ε: φ̇ = 1/ε; changes keep the phase continuous', 's',
          read_only=False, low=0.0, low_open=True),
    Param('p0', _D.p0, 'cost reference: h = p0 − p (the law needs h > 0)', 'power unit', read_only=False),
    Param('dither', _D.dither, 'dither pair u(φ)', read_only=False, choices=tuple(DITHERS)),
    Param('p_min', -math.inf, 'signal-lost gate: a sample below it (a dropout at the noise floor) is replaced '
          'by the last valid h, so the dish holds its pointing (-inf: no gate; must be below p0)',
          'power unit', read_only=False, allow_inf=True),
    Param('max_torque', [math.inf, math.inf], 'per-joint torque limit |τi| (inf: none)', 'N·m',
          read_only=False, low=0.0, low_open=True, length=2, allow_inf=True),
    Param('max_torque_rate', [math.inf, math.inf], 'per-joint torque rate limit |dτi/dt| (inf: none)', 'N·m/s',
          read_only=False, low=0.0, low_open=True, length=2, allow_inf=True),
    Param('resume_ramp_s', 1.0, 'after the power stream returns or on enable, the torque ramps from 0 to the '
          "law's over this time (0: no ramp)", 's', read_only=False, low=0.0),
    Param('max_abs_power', 1e6, 'a power sample with |p| above this is absurd: dropped and counted',
          'power unit', read_only=False, low=0.0, low_open=True),
    Param('start_enabled', True, 'publish the law from the start; false: zero torque until ~/enable true'),
    Param('joints', ['tilt', 'azimuth'], 'joint names of θ1 (tilt/elevation) and θ2 (azimuth): the order of '
          'the command array (list them in the same order in the effort controller) and of ~/state; '
          '/joint_states is matched by these names', length=2),
    Param('power_units', 'linear', 'unit of the power topic, p0 and max_abs_power: linear (e.g. W, paper '
          'units) or dB (dBm, dBW); h = p0 − p either way, nothing is converted', choices=('linear', 'dB')),
    Param('soft_limit_lower', [-math.inf, -math.inf], 'soft joint limits from /joint_states (safety only): '
          'below it, torque pushing further down is zeroed (-inf: none)', 'rad', read_only=False, length=2,
          allow_inf=True),
    Param('soft_limit_upper', [math.inf, math.inf], 'soft joint limits: above it, torque pushing further up '
          'is zeroed (inf: none)', 'rad', read_only=False, length=2, allow_inf=True),
    Param('joint_state_timeout', 0.5, 'joint states older than this disable the soft-limit check (not the '
          'controller)', 's', read_only=False, low=0.0, low_open=True),
    Param('rate_hz', 500.0, 'command rate (trigger timer) / power sample rate of the plant (trigger sample)',
          'Hz', low=0.0, low_open=True),
    Param('trigger', 'timer', 'timer: fixed-rate timer on the node clock; sample: answer each power sample '
          '(lockstep)', choices=('timer', 'sample')),
    Param('power_timeout', 0.5, 'watchdog: no fresh valid power sample for this long gives zero torque '
          '(trigger sample: law time)', 's', read_only=False, low=0.0, low_open=True),
    Param('busy_wait', 0.0, 'poll (yielding the CPU) this long for the next power sample before sleeping in '
          'each wait: trigger sample, and the paced loop (pacing loop) between ticks, where a vCPU that sleeps '
          'can wake late (0: always sleep)', 's', low=0.0, high=0.01),
    Param('pacing', 'auto', 'trigger timer: timer (an rclpy timer on the node clock), loop (a wall-clock paced '
          'loop that takes power samples without the executor, see tick_spin) or auto (loop on the system '
          'clock, as on a gimbal; timer with use_sim_time, where ticks must follow /clock)',
          choices=('auto', 'timer', 'loop')),
    Param('rt_priority', 0, 'trigger timer: SCHED_FIFO priority of the control loop (1-99; 0: normal '
          'scheduling).  Needs CAP_SYS_NICE / root; refused with a warning otherwise', low=0, high=99),
    Param('tick_spin', 0.0003, 'trigger timer: the ticks are paced by a loop on the wall clock that sleeps in '
          'the executor until this long before a tick, then spins to it (0: sleep to the tick)', 's',
          low=0.0, high=0.002),
    Param('publish_state', True, 'publish ~/state (h, phase, dither, torque)'),
    Param('wait_subscribers', [0, 0], 'trigger sample: subscribe to /received_power only once this many readers '
          'are matched on /effort_controller/commands and on ~/state (antenna-es run: the plant and the '
          'recorder; ~/state only with publish_state). The lockstep plant waits for that subscription, so no '
          'reader misses the first volatile answers', 'readers', low=0, length=2),
    Param('step_trace', '', 'trigger sample: write per-sample time marks (sample taken, command send begun '
          'and returned; perf_counter_ns) to this .npy file on exit, to split a lockstep step with '
          'plant_simulator\'s (antenna_es.analysis.steptrace); empty: off'),
]
ES_KEYS = ('k1', 'k2', 'epsilon', 'p0', 'dither', 'p_min')
SAFETY_KEYS = ('max_torque', 'max_torque_rate', 'power_timeout', 'resume_ramp_s', 'max_abs_power',
               'soft_limit_lower', 'soft_limit_upper', 'joint_state_timeout')
LATENCY_WINDOW = 30000        # sample-to-command ages kept for the latency statistics
JITTER_WINDOW = 30000          # timer periods kept for the rate/jitter statistics
#: The 1 Hz diagnostics take their statistics over the last this many ticks/commands: over all
#: 30000 they cost 5-6 ms of the control thread here (a deque to numpy), each second a late tick
DIAG_WINDOW = 1000
_ZERO = (0.0, 0.0)


class EsController(ParamNode):
    def __init__(self, stopper: Stopper) -> None:
        super().__init__('es_controller')
        self.params = ParamSet(self, PARAMS, check=self._check, apply=self._apply)
        p = self.params
        self.es = ESController(self._es_params(p.values))
        self.rate_hz = float(p['rate_hz'])
        self.trigger = p['trigger']
        self.joints = list(p['joints'])
        self.safety = Supervisor(self._safety_params(p.values), enabled=bool(p['start_enabled']))
        if self.trigger == 'sample':
            # lockstep: the stream's first sample is not a resume (no ramp), so the paper run stays exact
            self.safety.status.stale = False
        self.refresh_plain()
        self.cmd_pub = self.create_publisher(Float64MultiArray, '/effort_controller/commands', LOCKSTEP_QOS)
        self._send_cmd = raw_publisher(self.cmd_pub)         # CDR bytes, per period (nodes.wire)
        self._trace = StepTrace(p['step_trace']) if p['step_trace'] else None
        self.state_pub = (self.create_publisher(JointState, '~/state', LOCKSTEP_QOS)
                          if p['publish_state'] else None)
        self.power_topic = self.resolve_topic_name('/received_power')
        self.power_sub: Any = None
        if self.trigger != 'sample' or not any(p['wait_subscribers']):
            self._subscribe_power()
        self.joint_sub: Any = None
        self._ensure_joint_sub()
        self.enable_srv = self.create_service(SetBool, '~/enable', self.on_enable)
        self.guard = self.create_guard_condition(lambda: None)
        stopper.attach(self.guard)
        self.state = JointState()
        self.state.name = list(self.joints)
        self.samples = 0                    # power samples received (k of the next one)
        self.commands = 0
        self.power: float | None = None     # latest valid (screened) power sample
        self.power_time: float | None = None   # node-clock time of the latest valid sample, s
        self.power_wall: float | None = None   # perf_counter() at its reception (latency), s
        self.tick_times: deque[float] = deque(maxlen=JITTER_WINDOW)
        self.sample_ages: deque[float] = deque(maxlen=LATENCY_WINDOW)
        self.stale = False                  # watchdog fired (reported once per episode)
        self.h_invalid = False              # h = p0 − p <= 0 on the last law step (reported once)
        self._h_note: bool | None = None    # h invalid on the law step whose command is being published
        self.limits_unchecked = False       # soft limits set but joint states stale (reported once)
        self.counts = {'saturating': 0, 'rate_limited': 0, 'soft_limit': 0, 'h_invalid': 0}
        self._diag_counts = dict(self.counts)
        self._diag_dropped = 0
        self.sim_time = bool(self.get_parameter('use_sim_time').value)
        np.percentile(np.zeros(3), 99)      # numpy's first percentile costs ~16 ms: not in a tick's slack
        self.diag = Diagnostics(self, self._status)
        self.overruns = 0                   # trigger timer: ticks skipped because the loop ran late
        self.pacing = p['pacing']
        if self.pacing == 'auto':
            self.pacing = 'timer' if self.sim_time else 'loop'
        if self.trigger == 'timer' and self.pacing == 'timer':
            self.timer = self.create_timer(1.0 / self.rate_hz, self.on_tick)
        self._t_first_tick: float | None = None
        clock = 'sim time' if self.sim_time else 'system time'
        self.get_logger().info(
            f'ES law on {self.power_topic} -> {self.cmd_pub.topic_name}'
            f'{" and " + self.state_pub.topic_name if self.state_pub else ""}; trigger {self.trigger} at '
            f'{self.rate_hz:g} Hz ({clock}); k1 {p["k1"]:g}, k2 {p["k2"]:g}, epsilon {p["epsilon"]:g} s, '
            f'p0 {p["p0"]:g} ({p["power_units"]}), dither {p["dither"]}; joints {self.joints}; '
            f'{"enabled" if self.safety.status.enabled else "DISABLED (zero torque until ~/enable true)"}; '
            f'power_timeout {p["power_timeout"]:g} s, resume_ramp_s {p["resume_ramp_s"]:g} s, max_torque '
            f'{p["max_torque"]}, max_torque_rate {p["max_torque_rate"]}'
            + (f', soft limits {p["soft_limit_lower"]}..{p["soft_limit_upper"]} rad from '
               f'{self.joint_sub.topic_name}' if self.joint_sub is not None else ''))

    # -- parameters -------------------------------------------------------
    @staticmethod
    def _es_params(values: dict[str, Any]) -> ESParams:
        # max_torque is the supervisor's (saturation after the ramp), not the law's
        return ESParams(k1=values['k1'], k2=values['k2'], epsilon=values['epsilon'], p0=values['p0'],
                        dither=values['dither'], p_min=values['p_min'])

    @staticmethod
    def _safety_params(values: dict[str, Any]) -> SafetyParams:
        return SafetyParams(**{k: (tuple(values[k]) if isinstance(values[k], list) else values[k])
                               for k in SAFETY_KEYS})

    def _check(self, changes: dict[str, Any], values: dict[str, Any]) -> str | None:
        return (check_config(lambda: self._es_params(values))
                or check_config(lambda: self._safety_params(values)))

    def _apply(self, changes: dict[str, Any]) -> None:
        es_changes = {k: v for k, v in changes.items() if k in ES_KEYS}
        if es_changes:
            self.es.update(**es_changes)          # the phase is kept: a change of ε is phase continuous
        if any(k in SAFETY_KEYS for k in changes):
            self.safety.params = self._safety_params(self.params.values)   # limits only; state kept
            self._ensure_joint_sub()
        self.refresh_plain()

    def refresh_plain(self) -> None:
        """Whether samples may take core.fastpath's plain path (lockstep, the paper's law with no gate or
        limits): on every change of the law or its limits."""
        self._plain = self.trigger == 'sample' and plain_params(self.es, self.safety.params)

    def _ensure_joint_sub(self) -> None:
        """Subscribe to /joint_states once a soft limit is set (never before: the law needs no angle)."""
        if self.joint_sub is None and self.safety.params.has_soft_limits:
            self.joint_sub = self.create_subscription(JointState, '/joint_states', self.on_joint_state,
                                                      LOCKSTEP_QOS)

    def on_joint_state(self, msg: JointState) -> None:
        names = list(msg.name)
        pos = list(msg.position)
        if names:
            if not all(j in names for j in self.joints):
                self.get_logger().warning(f'{self.joint_sub.topic_name}: joints {self.joints} not all in '
                                          f'{names}; soft limits not checked', throttle_duration_sec=5.0)
                return
            pos = [pos[names.index(j)] if names.index(j) < len(pos) else math.nan for j in self.joints]
        self.safety.joint_state(self._now(), pos[:2] if len(pos) >= 2 else [math.nan, math.nan])

    def on_enable(self, request: Any, response: Any) -> Any:
        was = self.safety.status.enabled
        t = sample_time(self.samples, self.rate_hz) if self.trigger == 'sample' else self._now()
        self.safety.set_enabled(bool(request.data), t)
        state = 'enabled' if request.data else 'disabled'
        response.success = True
        response.message = (f'already {state}' if was == bool(request.data) else
                            state + (f': torque ramps up over {self.safety.params.resume_ramp_s:g} s'
                                     if request.data else ': zero torque'))
        self.get_logger().info(f'~/enable: {response.message}')
        return response

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    # -- the law ------------------------------------------------------------
    def on_power(self, raw: bytes) -> None:
        if self._trace is not None:
            self._trace.mark(TAKEN, self.samples)
        p = read_float64(raw)
        if p is None:                          # not the plain little-endian layout: through rclpy
            p = deserialize_message(raw, Float64).data
        elif self._plain:                      # lockstep, no gate or limits: screen, law and supervisor in one
            t = sample_time(self.samples, self.rate_hz)
            tau = plain_sample(self.es, self.safety, t, p)
            if tau is not None:
                self.samples += 1
                self.power, self.power_time, self.power_wall = p, t, time.perf_counter()
                self._h_note = False
                self._publish(t, tau)
                return
        t = sample_time(self.samples, self.rate_hz) if self.trigger == 'sample' else self._now()
        self.samples += 1
        if self.safety.accept_sample(t, p):
            self.power, self.power_time, self.power_wall = p, t, time.perf_counter()
        else:
            self.get_logger().warning(
                f'{self.power_topic}: dropped power sample {p!r} (non-finite or |p| > max_abs_power '
                f'{self.safety.params.max_abs_power:g}); {self.safety.status.samples_dropped} dropped so far',
                throttle_duration_sec=5.0)
        if self.trigger == 'sample':          # every sample is answered (a dropped one: from the last valid)
            self._publish(t, self._control(t))

    def on_tick(self) -> None:
        now = self._now()
        self.tick_times.append(now if self.sim_time else time.perf_counter())
        if self.es.t_last is not None and now < self.es.t_last:
            self.get_logger().warning(f'clock went back {self.es.t_last - now:.3f} s; dither phase held')
            self.es.t_last = now
        if self.power is None and self.safety.status.enabled:   # nothing measured yet: no command
            self._advance_phase(now)
            return
        self._publish(now, self._control(now))

    def _advance_phase(self, t: float) -> None:
        if self.es.t_last is not None:
            self.es.advance(t - self.es.t_last)
        self.es.t_last = t

    def _control(self, t: float) -> tuple[float, float]:
        """The law's torque at ``t`` (s, law time) through the safety supervisor."""
        sup = self.safety
        if sup.status.enabled and self.power is not None and not sup.is_stale(t):
            before = self.es.invalid_samples
            tau_law = self.es.step_one(t, self.power)
            self._h_note = self.es.invalid_samples > before
        else:                                  # disabled / stale: the phase runs on, the law is not asked
            self._advance_phase(t)
            tau_law = _ZERO
        return sup.command_pair(t, tau_law)

    def _note_h(self, invalid: bool) -> None:
        if invalid == self.h_invalid:
            return
        self.h_invalid = invalid
        p0 = self.es.params.p0
        if invalid:
            self.get_logger().warning(
                f'h = p0 - p = {p0 - self.power:.6g} <= 0 (p0 {p0:g} is not above the measured power '
                f'{self.power:g} {self.params["power_units"]}): the ES law needs h > 0; zero torque until it '
                f'is (raise p0)')
        else:
            self.get_logger().info(f'h = p0 - p = {p0 - self.power:.6g} > 0 again: ES law resumed')

    def _note_safety(self, t: float) -> None:
        st = self.safety.status
        for flag in ('saturating', 'rate_limited', 'soft_limit'):
            if flag in st.flags:
                self.counts[flag] += 1
        stale = st.stale and self.power is not None
        if stale != self.stale:
            self.stale = stale
            prm = self.safety.params
            if stale:
                self.get_logger().warning(
                    f'watchdog: no valid power sample on {self.power_topic} for '
                    f'{t - self.power_time:.3f} s (> power_timeout {prm.power_timeout:g} s): zero torque')
            else:
                self.get_logger().info(f'power samples back: torque ramps up over resume_ramp_s '
                                       f'{prm.resume_ramp_s:g} s')
        unchecked = self.safety.params.has_soft_limits and (
            'joint_states_stale' in st.flags or (self.limits_unchecked and not st.limits_checked))
        if self._t_first_tick is None:
            self._t_first_tick = t
        if unchecked and self.safety.joint_state_time is None and \
                t - self._t_first_tick <= self.safety.params.joint_state_timeout:
            unchecked = False                  # start-up grace: the first joint states may still be on their way
        if unchecked != self.limits_unchecked:
            self.limits_unchecked = unchecked
            if unchecked:
                self.get_logger().warning(
                    f'soft limits not checked: no /joint_states for {self.joints} within joint_state_timeout '
                    f'{self.safety.params.joint_state_timeout:g} s (the controller runs on)')
            else:
                self.get_logger().info('joint states back: soft limits checked again')

    def _publish(self, t: float, tau: tuple[float, float]) -> None:
        """Publish the command of ``_control(t)``, then log and count what it found (the plant
        waits for the command in lockstep, not for the bookkeeping)."""
        payload = pack_pair(tau[0], tau[1])
        if self._trace is None:
            self._send_cmd(payload)
        else:
            self._trace.send(self._send_cmd, payload, self.samples - 1)
        sent = time.perf_counter()
        if self._h_note is not None:
            self._note_h(self._h_note)
            self._h_note = None
        self._note_safety(t)
        self.commands += 1
        if self.power_wall is not None and not self.stale and self.safety.status.enabled:
            self.sample_ages.append(sent - self.power_wall)
        if self.state_pub is not None:
            st = self.state
            stamp_from_seconds(st.header.stamp, t)
            st.position = [self.es.params.p0 - self.power if self.power is not None else math.nan,
                           self.es.phase]
            st.velocity = list(self.es.dither_one())
            st.effort = [float(tau[0]), float(tau[1])]
            self.state_pub.publish(st)

    # -- loop ---------------------------------------------------------------
    def run(self, executor: Any, stopper: Stopper) -> None:
        if self.trigger == 'timer':
            self._set_rt_priority(int(self.params['rt_priority']))
            if self.pacing == 'loop':
                self._run_paced(executor, stopper)
            else:
                while not stopper.stopped:
                    executor.spin_once(timeout_sec=0.1)
            return
        if self.power_sub is None and not self._await_readers(executor, stopper):
            return
        fast = FastTake(self, self.power_sub, self.guard, self.params['busy_wait'])
        slow = WallRate(LOCKSTEP_SERVICE_PERIOD)
        while not stopper.stopped:
            msg = fast.take(0.02)
            if msg is not None:
                self.on_power(msg)
            if msg is None or slow.due():
                service_executor(executor)

    def _subscribe_power(self) -> None:
        self.power_sub = self.create_subscription(Float64, '/received_power', self.on_power, LOCKSTEP_QOS,
                                                  raw=True)            # CDR bytes: nodes.wire

    def _await_readers(self, executor: Any, stopper: Stopper) -> bool:
        """trigger sample with ``wait_subscribers``: hold off the power subscription (and so the
        lockstep plant's first sample) until the command and state writers have matched that many
        readers; a reader the graph lists may not be matched yet, and it would miss the first answers.
        False if stopped first."""
        wanted = list(zip((self.cmd_pub, self.state_pub), self.params['wait_subscribers']))
        while not stopper.stopped:
            missing = [f'{want} on {topic} ({have} so far)' for topic, want, have in readers_short(wanted)]
            if not missing:
                self._subscribe_power()
                return True
            self.get_logger().info('waiting for matched readers (wait_subscribers): ' + ', '.join(missing),
                                   throttle_duration_sec=5.0)
            executor.spin_once(timeout_sec=0.01)
        return False

    def _set_rt_priority(self, priority: int) -> None:
        """Real-time scheduling for the control loop, as on a gimbal computer (opt-in)."""
        if priority <= 0:
            return
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            self.get_logger().info(f'control loop runs SCHED_FIFO priority {priority}')
        except (OSError, AttributeError) as exc:
            self.get_logger().warning(f'rt_priority {priority} refused ({exc}); normal scheduling')

    def _run_paced(self, executor: Any, stopper: Stopper) -> None:
        """Fixed-rate ticks paced on the wall clock (as a hardware control loop is).

        rclpy's timer wakes through the executor's wait set, and every power
        sample costs a full executor round (100-300 us here) that a tick can
        fall behind.  This loop waits on the power subscription alone
        (:class:`FastTake`) until ``tick_spin`` before the tick, handling each
        sample as it comes, spins the rest of the way, ticks, and gives the
        executor (parameter services, ``~/enable``, diagnostics) a turn every
        ``SERVICE_PERIOD`` just after a tick, where the period has the most
        slack.  Joint states (soft limits) are drained at every wake-up.  The
        law's time is still the node's clock, so the dither phase follows it.
        A tick that runs into a later slot drops the slots it overran (counted
        in ``overruns``, :func:`antenna_es.core.pacing.next_slot`), never bunched.
        """
        period = 1.0 / self.rate_hz
        spin = float(self.params['tick_spin'])
        fast = FastTake(self, self.power_sub, self.guard, float(self.params['busy_wait']))
        slow = WallRate(SERVICE_PERIOD)
        nxt = time.perf_counter() + period
        while not stopper.stopped:
            wait = nxt - time.perf_counter() - spin
            if wait > 0.0:
                msg = fast.take(wait)
                if msg is not None:
                    self.on_power(msg)
                if self.joint_sub is not None:
                    drain(self.joint_sub, self.on_joint_state)
                continue
            while time.perf_counter() < nxt:
                pass
            self.on_tick()
            nxt, missed = next_slot(nxt, time.perf_counter(), period)
            self.overruns += missed
            if slow.due():
                service_executor(executor, rounds=2)

    def on_exit(self) -> None:
        if self._trace is not None:
            self.get_logger().info(f'step trace: {self._trace.save()}')
        self.cmd_pub.publish(pack_pair(0.0, 0.0))
        self.cmd_pub.wait_for_all_acked(_duration(0.5))
        stats = self.rate_stats()
        extra = (f'; achieved {stats["rate_hz"]:.1f} Hz, period jitter mean {stats["jitter_mean_s"] * 1e6:.0f} us, '
                 f'p99 {stats["jitter_p99_s"] * 1e6:.0f} us' if stats else '')
        lat = self.latency_stats()
        if lat:
            extra += (f'; sample-to-command latency p50 {lat["latency_p50_s"] * 1e6:.0f} us, '
                      f'p99 {lat["latency_p99_s"] * 1e6:.0f} us')
        self.get_logger().info(f'stopped: {self.samples} power samples ({self.safety.status.samples_dropped} '
                               f'dropped), {self.commands} commands, {self.es.invalid_samples} steps with h <= 0, '
                               f'final zero command sent{extra}')

    # -- diagnostics ----------------------------------------------------------
    def rate_stats(self, last: int | None = None) -> dict[str, float] | None:
        """Timer mode: achieved rate and |period − nominal| (mean, p99) over the ``last`` ticks
        (None: all kept, JITTER_WINDOW)."""
        if self.trigger != 'timer' or len(self.tick_times) < 3:
            return None
        t = _recent(self.tick_times, last)
        period = np.diff(t)
        dev = np.abs(period - 1.0 / self.rate_hz)
        return {'rate_hz': float(1.0 / period.mean()), 'jitter_mean_s': float(dev.mean()),
                'jitter_p99_s': float(np.percentile(dev, 99)),
                'clock': 'sim' if self.sim_time else 'wall'}

    def latency_stats(self, last: int | None = None) -> dict[str, float] | None:
        """Age of the power sample each of the ``last`` commands answered (receive → publish, wall
        clock), p50/p99 s."""
        if len(self.sample_ages) < 3:
            return None
        ages = _recent(self.sample_ages, last)
        return {'latency_p50_s': float(np.percentile(ages, 50)), 'latency_p99_s': float(np.percentile(ages, 99))}

    def _status(self) -> tuple[int, str, dict[str, Any]]:
        """1 Hz: level, message and keys (the counters are totals; ``saturating`` etc.: since the last status)."""
        st = self.safety.status
        since = {k: self.counts[k] - self._diag_counts[k] for k in self.counts}
        dropped_now = st.samples_dropped - self._diag_dropped
        self._diag_counts, self._diag_dropped = dict(self.counts), st.samples_dropped
        stats = self.rate_stats(DIAG_WINDOW)
        values: dict[str, Any] = {
            'enabled': st.enabled, 'stale': self.stale, 'saturating': since['saturating'] > 0,
            'rate_limited': since['rate_limited'] > 0, 'soft_limit_active': since['soft_limit'] > 0,
            'soft_limits_checked': (not self.limits_unchecked) if self.safety.params.has_soft_limits else 'off',
            'h_invalid': self.h_invalid,
            'achieved_rate_hz': f'{stats["rate_hz"]:.2f}' if stats else 'n/a',
            'rate_setpoint_hz': self.rate_hz,
            'period_jitter_p99_s': f'{stats["jitter_p99_s"]:.6f}' if stats else 'n/a',
            'samples_received': self.samples, 'samples_dropped': st.samples_dropped,
            'commands_published': self.commands, 'overruns': self.overruns, 'h_invalid_count': self.es.invalid_samples,
            'saturated_count': self.counts['saturating'], 'rate_limited_count': self.counts['rate_limited'],
            'soft_limit_count': self.counts['soft_limit'], 'watchdog_trips': st.stale_events,
            'ramp': f'{st.ramp:.3f}', 'trigger': self.trigger, 'power_units': self.params['power_units'],
            'joints': ','.join(self.joints), 'phase': f'{self.es.phase:.6f}',
        }
        lat = self.latency_stats(DIAG_WINDOW)
        if lat:
            values.update({k: f'{v:.6f}' for k, v in lat.items()})
        errors, warns, notes = [], [], []
        if self.stale:
            errors.append(f'watchdog: no valid power sample for > power_timeout '
                          f'{self.safety.params.power_timeout:g} s, zero torque')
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
        if stats and self.trigger == 'timer' and not self.sim_time and \
                abs(stats['rate_hz'] - self.rate_hz) > 0.01 * self.rate_hz:
            warns.append(f'achieved rate {stats["rate_hz"]:.1f} Hz is off the {self.rate_hz:g} Hz setpoint by > 1 %')
        for key, text in (('saturating', 'saturating'), ('rate_limited', 'rate limited'),
                          ('soft_limit', 'at a soft limit')):
            if since[key]:
                notes.append(text)
        level = Diagnostics.ERROR if errors else Diagnostics.WARN if warns else Diagnostics.OK
        message = '; '.join(errors + warns + notes) or 'running'
        if not errors and not warns and notes:
            message = 'running (' + ', '.join(notes) + ')'
        return level, message, values


def _recent(values: deque[float], last: int | None) -> np.ndarray:
    """The ``last`` entries of ``values`` (all: None) as an array, oldest first."""
    if last is None or last >= len(values):
        return np.fromiter(values, float, count=len(values))
    return np.fromiter(islice(reversed(values), last), float, count=last)[::-1]


def _duration(seconds: float) -> Any:
    from rclpy.duration import Duration
    return Duration(nanoseconds=int(seconds * 1e9))


def main(args: list[str] | None = None) -> int:
    return run_node(EsController, args)


if __name__ == '__main__':
    sys.exit(main())
