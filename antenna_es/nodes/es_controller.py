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

``~/state`` (sensor_msgs/JointState, joints ``tilt``/``azimuth``): stamp = the
law's time, ``position = [h, φ]``, ``velocity = u(φ) = [u1, u2]``,
``effort = [τ1, τ2]``.  Live parameters: k1, k2, epsilon (phase continuous),
p0, dither, max_torque, power_timeout.  On SIGINT/SIGTERM it publishes a zero
command, then exits 0.
"""
from __future__ import annotations

import math
import sys
import time
from collections import deque
from typing import Any

import numpy as np
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

from antenna_es.core.es_law import DITHERS, ESController, ESParams
from antenna_es.core.loop import sample_time
from antenna_es.nodes._common import (ParamNode, LOCKSTEP_QOS, Diagnostics, FastTake, Param, ParamSet, Stopper, WallRate,
                                      check_config, run_node, service_executor, stamp_from_seconds)

_D = ESParams()
PARAMS = [
    Param('k1', _D.k1, 'ES gain of joint 1 (tilt, θ1)', 'N·m/(cost unit)', read_only=False, low=0.0),
    Param('k2', _D.k2, 'ES gain of joint 2 (azimuth, θ2)', 'N·m/(cost unit)', read_only=False, low=0.0),
    Param('epsilon', _D.epsilon, 'dither time scale ε: φ̇ = 1/ε; changes keep the phase continuous', 's',
          read_only=False, low=0.0, low_open=True),
    Param('p0', _D.p0, 'cost reference: h = p0 − p (the law needs h > 0)', 'power unit', read_only=False),
    Param('dither', _D.dither, 'dither pair u(φ)', read_only=False, choices=tuple(DITHERS)),
    Param('max_torque', [math.inf, math.inf], 'per-joint torque limit |τi| (inf: none)', 'N·m',
          read_only=False, low=0.0, low_open=True, length=2, allow_inf=True),
    Param('rate_hz', 500.0, 'command rate (trigger timer) / power sample rate of the plant (trigger sample)',
          'Hz', low=0.0, low_open=True),
    Param('trigger', 'timer', 'timer: fixed-rate timer on the node clock; sample: answer each power sample '
          '(lockstep)', choices=('timer', 'sample')),
    Param('power_timeout', 0.5, 'trigger timer: a power sample older than this gives zero torque (0: never)',
          's', read_only=False, low=0.0),
    Param('busy_wait', 0.0, 'trigger sample: poll for the next sample this long before sleeping (0: always '
          'sleep)', 's', low=0.0, high=0.01),
    Param('publish_state', True, 'publish ~/state (h, phase, dither, torque)'),
]
ES_KEYS = ('k1', 'k2', 'epsilon', 'p0', 'dither', 'max_torque')
JITTER_WINDOW = 30000          # timer periods kept for the rate/jitter statistics


class EsController(ParamNode):
    def __init__(self, stopper: Stopper) -> None:
        super().__init__('es_controller')
        self.params = ParamSet(self, PARAMS, check=self._check, apply=self._apply)
        p = self.params
        self.es = ESController(self._es_params(p.values))
        self.rate_hz = float(p['rate_hz'])
        self.trigger = p['trigger']
        self.cmd_pub = self.create_publisher(Float64MultiArray, '/effort_controller/commands', LOCKSTEP_QOS)
        self.state_pub = (self.create_publisher(JointState, '~/state', LOCKSTEP_QOS)
                          if p['publish_state'] else None)
        self.power_sub = self.create_subscription(Float64, '/received_power', self.on_power, LOCKSTEP_QOS)
        self.guard = self.create_guard_condition(lambda: None)
        stopper.attach(self.guard)
        self.cmd = Float64MultiArray()
        self.cmd.data = [0.0, 0.0]
        self.state = JointState()
        self.state.name = ['tilt', 'azimuth']
        self.samples = 0                    # power samples received (k of the next one)
        self.commands = 0
        self.nan_samples = 0
        self.power: float | None = None
        self.power_time: float | None = None   # node-clock time of the latest sample, s
        self.tick_times: deque[float] = deque(maxlen=JITTER_WINDOW)
        self.stale = False
        self.sim_time = bool(self.get_parameter('use_sim_time').value)
        self.diag = Diagnostics(self, self._status)
        if self.trigger == 'timer':
            self.timer = self.create_timer(1.0 / self.rate_hz, self.on_tick)
        clock = 'sim time' if self.sim_time else 'system time'
        self.get_logger().info(
            f'ES law on {self.power_sub.topic_name} -> {self.cmd_pub.topic_name}'
            f'{" and " + self.state_pub.topic_name if self.state_pub else ""}; trigger {self.trigger} at '
            f'{self.rate_hz:g} Hz ({clock}); k1 {p["k1"]:g}, k2 {p["k2"]:g}, epsilon {p["epsilon"]:g} s, '
            f'p0 {p["p0"]:g}, dither {p["dither"]}')

    # -- parameters -------------------------------------------------------
    @staticmethod
    def _es_params(values: dict[str, Any]) -> ESParams:
        return ESParams(k1=values['k1'], k2=values['k2'], epsilon=values['epsilon'], p0=values['p0'],
                        dither=values['dither'], max_torque=tuple(values['max_torque']))

    def _check(self, changes: dict[str, Any], values: dict[str, Any]) -> str | None:
        return check_config(lambda: self._es_params(values))

    def _apply(self, changes: dict[str, Any]) -> None:
        es_changes = {k: (tuple(v) if k == 'max_torque' else v) for k, v in changes.items() if k in ES_KEYS}
        if es_changes:
            self.es.update(**es_changes)          # the phase is kept: a change of ε is phase continuous

    # -- the law ------------------------------------------------------------
    def on_power(self, msg: Float64) -> None:
        p = msg.data
        if not math.isfinite(p):
            self.nan_samples += 1
            self.get_logger().warning(f'{self.power_sub.topic_name}: non-finite power {p!r}; zero torque '
                                      f'for this sample', throttle_duration_sec=5.0)
        if self.trigger == 'sample':
            t = sample_time(self.samples, self.rate_hz)
            self.samples += 1
            tau = self.es.step(t, p)          # NaN: h > 0 fails, the law gives zero torque
            self._publish(t, tau, p)
        else:
            self.samples += 1
            self.power = p
            self.power_time = self.get_clock().now().nanoseconds * 1e-9

    def on_tick(self) -> None:
        now = self.get_clock().now().nanoseconds * 1e-9
        self.tick_times.append(now if self.sim_time else time.perf_counter())
        if self.es.t_last is not None and now < self.es.t_last:
            self.get_logger().warning(f'clock went back {self.es.t_last - now:.3f} s; dither phase held')
            self.es.t_last = now
        if self.power is None:                      # nothing measured yet: no command, the phase runs on
            if self.es.t_last is not None:
                self.es.advance(now - self.es.t_last)
            self.es.t_last = now
            return
        timeout = self.params['power_timeout']
        stale = timeout > 0 and now - self.power_time > timeout
        if stale != self.stale:
            self.stale = stale
            if stale:
                self.get_logger().warning(f'no power sample for {now - self.power_time:.2f} s '
                                          f'(> power_timeout {timeout:g} s): zero torque')
            else:
                self.get_logger().info('power samples back: ES law resumed')
        tau = self.es.step(now, self.power)
        if stale:
            tau = np.zeros(2)
        self._publish(now, tau, self.power)

    def _publish(self, t: float, tau: np.ndarray, p: float) -> None:
        self.cmd.data[0] = float(tau[0])
        self.cmd.data[1] = float(tau[1])
        self.cmd_pub.publish(self.cmd)
        self.commands += 1
        if self.state_pub is not None:
            st = self.state
            stamp_from_seconds(st.header.stamp, t)
            st.position = [self.es.params.p0 - p, self.es.phase]
            st.velocity = self.es.dither().tolist()
            st.effort = [float(tau[0]), float(tau[1])]
            self.state_pub.publish(st)

    # -- loop ---------------------------------------------------------------
    def run(self, executor: Any, stopper: Stopper) -> None:
        if self.trigger == 'timer':
            while not stopper.stopped:
                executor.spin_once(timeout_sec=0.1)
            return
        fast = FastTake(self, self.power_sub, self.guard, self.params['busy_wait'])
        slow = WallRate(0.02)
        while not stopper.stopped:
            msg = fast.take(0.02)
            if msg is not None:
                self.on_power(msg)
            if msg is None or slow.due():
                service_executor(executor)

    def on_exit(self) -> None:
        self.cmd.data[0] = 0.0
        self.cmd.data[1] = 0.0
        self.cmd_pub.publish(self.cmd)
        self.cmd_pub.wait_for_all_acked(_duration(0.5))
        stats = self.rate_stats()
        extra = (f'; achieved {stats["rate_hz"]:.1f} Hz, period jitter mean {stats["jitter_mean_s"] * 1e6:.0f} us, '
                 f'p99 {stats["jitter_p99_s"] * 1e6:.0f} us' if stats else '')
        self.get_logger().info(f'stopped: {self.samples} power samples, {self.commands} commands, '
                               f'{self.es.invalid_samples} samples with h <= 0, final zero command sent{extra}')

    # -- diagnostics ----------------------------------------------------------
    def rate_stats(self) -> dict[str, float] | None:
        """Timer mode: achieved rate and |period − nominal| (mean, p99) over the last ticks."""
        if self.trigger != 'timer' or len(self.tick_times) < 3:
            return None
        t = np.asarray(self.tick_times)
        period = np.diff(t)
        dev = np.abs(period - 1.0 / self.rate_hz)
        return {'rate_hz': float(1.0 / period.mean()), 'jitter_mean_s': float(dev.mean()),
                'jitter_p99_s': float(np.percentile(dev, 99)),
                'clock': 'sim' if self.sim_time else 'wall'}

    def _status(self) -> tuple[int, str, dict[str, Any]]:
        values: dict[str, Any] = {'trigger': self.trigger, 'samples': self.samples, 'commands': self.commands,
                                  'invalid_samples': self.es.invalid_samples, 'phase': self.es.phase,
                                  'saturated_steps': self.es.saturated_steps}
        stats = self.rate_stats()
        if stats:
            values.update(stats)
        if self.samples == 0:
            return Diagnostics.WARN, f'waiting for {self.power_sub.topic_name}', values
        if self.stale:
            return Diagnostics.WARN, 'power samples stale: zero torque', values
        return Diagnostics.OK, 'running', values


def _duration(seconds: float) -> Any:
    from rclpy.duration import Duration
    return Duration(nanoseconds=int(seconds * 1e9))


def main(args: list[str] | None = None) -> int:
    return run_node(EsController, args)


if __name__ == '__main__':
    sys.exit(main())
