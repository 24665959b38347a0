"""``es_controller``: the extremum-seeking law of eq. (control) as a ROS 2 node.

Subscribes to the received power only (``/received_power``, std_msgs/Float64;
never to joint states for the law: no angle is measured) and publishes the
torque ``[τ1, τ2]`` on ``/effort_controller/commands`` (Float64MultiArray,
what ros2_control's JointGroupEffortController takes).  The law, its safety
supervisor and the bookkeeping are :class:`antenna_es.core.controller.Controller`;
this node wires them to topics, parameters and services.

``trigger``: ``timer`` (realtime and hardware) answers the latest sample at a
fixed rate on the node's clock; ``sample`` (lockstep with plant_simulator)
answers every sample k at once at the law's time ``k / rate_hz``, the exact
sequence of :func:`antenna_es.core.loop.simulate`.  ``~/state``
(sensor_msgs/JointState): ``position = [h, φ]``, ``velocity = u(φ)``,
``effort`` = the published torque, ``header.frame_id`` = the pointing mode).
``~/enable`` (std_srvs/SetBool) switches the output (disabled: zero torque at
the control rate).  With ``modes.enabled`` the pointing modes drive the law
(SEARCH on ``/joint_states``; ``~/mode``, ``~/search`` ...: nodes.es_modes).  On SIGINT/SIGTERM it
publishes a zero command and a last ``/diagnostics`` status ('stopped', with
the whole run's rate, jitter and latency), then exits 0.  Parameters and
topics: docs/nodes.md.
"""
from __future__ import annotations

import sys
import time
from typing import Any

from geometry_msgs.msg import PointStamped
from rclpy.duration import Duration
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

from antenna_es.core.controller import Controller
from antenna_es.core.es_law import ESController
from antenna_es.core.pacing import next_slot
from antenna_es.core.safety import Supervisor
from antenna_es.core.timing import sample_time
from antenna_es.nodes import _trace
from antenna_es.nodes.clocked import ClockedTicks
from antenna_es.nodes.diagnostics import Diagnostics
from antenna_es.nodes.es_modes import ModesPort, mode_manager
from antenna_es.nodes.params import Param, ParamNode, ParamSet, check_config
from antenna_es.nodes.qos import LOCKSTEP_QOS, SENSOR_QOS
from antenna_es.nodes.rclpy_private import FastTake, drain, raw_publisher, service_executor
from antenna_es.nodes.runtime import (
    LOCKSTEP_SERVICE_PERIOD,
    SERVICE_PERIOD,
    Stopper,
    WallRate,
    exit_process,
    readers_short,
    run_node,
    set_rt_priority,
    stamp_from_seconds,
    wait_until_ready,
)
from antenna_es.nodes.specs import ES_CONTROLLER as PARAMS
from antenna_es.nodes.specs import ES_KEYS, SAFETY_KEYS, controller_check, law_from, modes_from, safety_from
from antenna_es.nodes.wire import joint_values, pack_pair, read_power

#: ticks and commands the 1 Hz diagnostics take their statistics over (a whole minute's would stall a tick)
DIAG_WINDOW = 1000
#: the paced loop sleeps until this long before a tick, then spins to it (a sleeping vCPU wakes late)
TICK_SPIN = 0.0003


class EsController(ParamNode):
    EXTRA_PARAMS: list[Param] = []             # a subclass's own (baseline_controller)
    scheduling = 'normal'                      # the control loop's, in words (diagnostics)

    def __init__(self, stopper: Stopper) -> None:
        super().__init__('es_controller')
        self.params = ParamSet(self, PARAMS + self.EXTRA_PARAMS, check=self._check, apply=self._apply)
        p = self.params
        self.rate_hz = float(p['rate_hz'])
        self.trigger = p['trigger']
        self.joints = list(p['joints'])
        self.stamped = p['power_input'] == 'stamped'
        self.power_topic = self.resolve_topic_name('/received_power_stamped' if self.stamped else '/received_power')
        law, sup = ESController(law_from(p.values)), Supervisor(safety_from(p.values), enabled=bool(p['start_enabled']))
        self.ctl = Controller(law, sup, self.rate_hz, lockstep=self.trigger == 'sample', power_topic=self.power_topic,
                              modes=mode_manager(p.values, law, sup.params))
        self.ctl.max_delay_over_epsilon = float(p['max_delay_over_epsilon'])
        self.cmd_pub = self.create_publisher(Float64MultiArray, '/effort_controller/commands', LOCKSTEP_QOS)
        self._send_cmd = raw_publisher(self.cmd_pub)         # CDR bytes, per period (nodes.wire)
        self._trace = _trace.from_env('es_controller')
        self.state_pub = self.create_publisher(JointState, '~/state', LOCKSTEP_QOS) if p['publish_state'] else None
        self.power_sub: Any = None
        if self.trigger != 'sample' or not any(p['wait_subscribers']):
            self._subscribe_power()
        self.joint_sub: Any = None
        self._ensure_joint_sub()
        self.guard = self.create_guard_condition(lambda: None)
        self.modes = ModesPort(self)             # ~/mode, the encoders, ~/enable and the mode services
        stopper.attach(self.guard)
        self.state = JointState()
        self.state.name = list(self.joints)
        self.sim_time = bool(self.get_parameter('use_sim_time').value)
        self.diag = Diagnostics(self, self._status)
        self.pacing = p['pacing']
        if self.pacing == 'auto':
            self.pacing = 'clock' if self.sim_time else 'loop'
        if self.trigger == 'timer' and self.pacing == 'timer':
            self.timer = self.create_timer(1.0 / self.rate_hz, self.on_tick)
        sup = self.ctl.safety
        self.get_logger().info(
            f'ES law on {self.power_topic} -> {self.cmd_pub.topic_name}; trigger {self.trigger} at {self.rate_hz:g} '
            f'Hz ({"sim" if self.sim_time else "system"} time); k1 {p["k1"]:g}, k2 {p["k2"]:g}, epsilon '
            f'{p["epsilon"]:g} s, p0 {p["p0"]:g}, dither {p["dither"]}; joints {self.joints}; '
            f'{"enabled" if sup.status.enabled else "DISABLED (zero torque until ~/enable)"}')

    # -- parameters -------------------------------------------------------
    def _check(self, changes: dict[str, Any], values: dict[str, Any]) -> str | None:
        bad = controller_check(values) or check_config(lambda: law_from(values)) or \
            check_config(lambda: safety_from(values)) or check_config(lambda: modes_from(values))
        if bad or not hasattr(self, 'ctl') or not {'epsilon', 'dither', 'max_delay_over_epsilon'} & set(changes):
            return bad          # (live: refused when predicted unstable on the measured input)
        return self.ctl.refuse_law(law_from(values), float(values['max_delay_over_epsilon']))

    def _apply(self, changes: dict[str, Any]) -> None:
        es_changes = {k: v for k, v in changes.items() if k in ES_KEYS}
        if es_changes:
            self.ctl.law.update(**es_changes)     # the phase is kept: a change of ε is phase continuous
        if 'max_delay_over_epsilon' in changes:
            self.ctl.max_delay_over_epsilon = float(changes['max_delay_over_epsilon'])
        if any(k in SAFETY_KEYS for k in changes):
            self.ctl.safety.params = safety_from(self.params.values)   # limits only; state kept
            self._ensure_joint_sub()

    def _ensure_joint_sub(self) -> None:
        """Subscribe to /joint_states once a soft limit is set (never before: the law needs no angle)."""
        if self.joint_sub is None and self.ctl.safety.params.has_soft_limits and self.ctl.modes is None:
            self.joint_sub = self.create_subscription(JointState, '/joint_states', self.on_joint_state,
                                                      LOCKSTEP_QOS)

    def on_joint_state(self, msg: JointState) -> None:
        values = joint_values(msg, self.joints)
        if values is None:
            self.get_logger().warning(f'{self.joint_sub.topic_name}: joints {self.joints} not all in '
                                      f'{list(msg.name)}; soft limits not checked', throttle_duration_sec=5.0)
            return
        self.ctl.safety.joint_state(self._now(), values[0])     # (non-finite: refused there)

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    # -- samples and periods ------------------------------------------------
    def on_power(self, raw: bytes) -> None:
        k = self.ctl.samples
        if self._trace is not None:
            self._trace.mark(_trace.TAKEN, k)
        p, stamp = read_power(raw, self.stamped)
        t = sample_time(k, self.rate_hz) if self.trigger == 'sample' else self._now()
        dropped = self.ctl.receive(t, p, time.perf_counter(), stamp)
        if dropped:
            self.get_logger().warning(dropped, throttle_duration_sec=5.0)
        if self.trigger == 'sample':          # every sample is answered (a dropped one: from the last valid)
            self.modes.before_command(t)
            self._publish(t, self.ctl.command(t), k)

    def on_tick(self, slot: float | None = None, now: float | None = None) -> None:
        now = self._now() if now is None else now      # (pacing clock: the /clock time of the tick)
        self.ctl.tick(now if self.sim_time else time.perf_counter(), slot)    # slot: the paced loop's
        law = self.ctl.law
        if law.t_last is not None and now < law.t_last:
            self.get_logger().warning(f'clock went back {law.t_last - now:.3f} s; dither phase held')
            law.t_last = now
        self.modes.before_command(now)
        self._publish(now, self.ctl.command(now), self.ctl.commands)   # (zero until samples arrive)

    def _publish(self, t: float, tau: tuple[float, float], k: int) -> None:
        """Publish a command at once (the lockstep plant waits for it), then the bookkeeping."""
        payload = pack_pair(tau[0], tau[1])
        if self._trace is None:
            self._send_cmd(payload)
        else:
            self._trace.send(self._send_cmd, payload, k)
        mode = self.modes.after_command()
        log = self.get_logger()
        for level, text in self.ctl.sent(t, time.perf_counter()):
            if level == 'warning':                 # (rclpy fixes a call site's severity: one each)
                log.warning(text)
            else:
                log.info(text)
        if self.state_pub is not None:
            st = self.state
            stamp_from_seconds(st.header.stamp, t)
            st.header.frame_id = mode
            h, phase, u1, u2 = self.ctl.state()
            st.position, st.velocity, st.effort = [h, phase], [u1, u2], [float(tau[0]), float(tau[1])]
            self.state_pub.publish(st)

    # -- loops ----------------------------------------------------------------
    def run(self, executor: Any, stopper: Stopper) -> None:
        self.modes.attach(executor, stopper)
        if self.trigger == 'timer':
            self.scheduling = set_rt_priority(self.get_logger(), int(self.params['rt_priority']))
            if self.pacing == 'loop':
                self._run_paced(executor, stopper)
            elif self.pacing == 'clock':
                ClockedTicks(self, 1.0 / self.rate_hz, lambda t: self.on_tick(now=t)).run(
                    self, executor, stopper, self.power_sub, self.on_power, self.guard)
            else:
                while not stopper.stopped:
                    executor.spin_once(timeout_sec=0.1)
            return
        if self.power_sub is None and not self._await_readers(executor, stopper):
            return
        fast = FastTake(self, self.power_sub, self.guard, executor, self.params['busy_wait'])
        slow = WallRate(LOCKSTEP_SERVICE_PERIOD)
        while not stopper.stopped:
            msg = fast.take(0.02)
            if msg is not None:
                self.on_power(msg)
            if msg is None or slow.due():
                service_executor(executor)

    def _subscribe_power(self) -> None:
        # lockstep needs every sample (reliable); a timer controller hears reliable and best-effort
        # (SensorDataQoS) receivers alike
        qos = LOCKSTEP_QOS if self.trigger == 'sample' else SENSOR_QOS
        self.power_sub = self.create_subscription(PointStamped if self.stamped else Float64, self.power_topic,
                                                  self.on_power, qos, raw=True)       # CDR bytes: nodes.wire

    def _await_readers(self, executor: Any, stopper: Stopper) -> bool:
        """``wait_subscribers``: hold off the power subscription (so the lockstep plant's first sample)
        until the command and state writers have matched that many readers, so none misses the
        first answers; False if stopped first."""
        wanted = list(zip((self.cmd_pub, self.state_pub), self.params['wait_subscribers']))
        if not wait_until_ready(executor, stopper, lambda: [f'{want} on {topic} ({have} so far)' for topic, want, have
                                                            in readers_short(wanted)],
                                self.get_logger(), what='waiting for matched readers (wait_subscribers):'):
            return False
        self._subscribe_power()
        return True

    def _run_paced(self, executor: Any, stopper: Stopper) -> None:
        """Fixed-rate ticks paced on the wall clock, as a hardware control loop is: wait on the power
        subscription alone (handling each sample) until TICK_SPIN before the tick, spin to it, tick,
        and give the executor a turn every SERVICE_PERIOD just after a tick.  A tick that ran into a
        later slot drops the slots it overran (core.pacing.next_slot; counted as overruns)."""
        period = 1.0 / self.rate_hz
        fast = FastTake(self, self.power_sub, self.guard, executor, float(self.params['busy_wait']))
        slow = WallRate(SERVICE_PERIOD)
        nxt = time.perf_counter() + period
        while not stopper.stopped:
            wait = nxt - time.perf_counter() - TICK_SPIN
            if wait > 0.0:
                msg = fast.take(wait)
                if msg is not None:
                    self.on_power(msg)
                if self.joint_sub is not None:
                    drain(self.joint_sub, self.on_joint_state)
                continue
            while time.perf_counter() < nxt:
                pass
            self.on_tick(nxt)
            nxt = next_slot(nxt, time.perf_counter(), period)[0]
            if slow.due():
                service_executor(executor, rounds=2)

    def on_exit(self) -> None:
        self.cmd_pub.publish(pack_pair(0.0, 0.0))
        level, message, values = self._status(window=None)
        self.diag.publish((level, 'stopped: ' + message, values))
        for pub in (self.cmd_pub, self.diag.pub):
            pub.wait_for_all_acked(Duration(seconds=0.5))
        self.get_logger().info(f'stopped: {values["samples_received"]} power samples ({values["samples_dropped"]} '
                               f'dropped), {values["commands_published"]} commands; final zero command sent')

    def _status(self, window: int | None = DIAG_WINDOW) -> tuple[int, str, dict[str, Any]]:
        level, message, values = self.ctl.status(window, realtime_clock=self.trigger == 'timer' and not self.sim_time)
        values.update(trigger=self.trigger, power_units=self.params['power_units'], joints=','.join(self.joints),
                      scheduling=self.scheduling)
        return level, message, values


def main(args: list[str] | None = None) -> None:
    exit_process(run_node(EsController, args))


if __name__ == '__main__':
    sys.exit(main())
