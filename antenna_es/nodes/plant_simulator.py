"""``plant_simulator``: the antenna and its receiver (:class:`antenna_es.core.simulator.PlantSimulation`).

Holds the latest command (``/effort_controller/commands`` ``[τ1, τ2]``; anything else is rejected and
counted); publishes ``/received_power`` (the receiver's reports), ``/joint_states`` and, with
``publish_clock``, ``/clock``.  ``lockstep``: publish p_k, wait for τ_k, integrate a period (the loop of
:func:`antenna_es.core.loop.simulate`); ``realtime``: paced by the wall clock.  After ``duration`` s of
sim time: a last ``/diagnostics`` status ('finished', ``wall_time_s``) and exit 0.  See docs/nodes.md.
"""
from __future__ import annotations

import sys
import time
from dataclasses import replace
from typing import Any

from geometry_msgs.msg import Vector3Stamped
from rclpy.duration import Duration
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

from antenna_es.core.realtime import RealtimeLoop
from antenna_es.core.simulator import PlantSimulation
from antenna_es.nodes import _trace
from antenna_es.nodes.diagnostics import Diagnostics
from antenna_es.nodes.lockstep import SourceSync, take_until, writers_matched
from antenna_es.nodes.params import ParamNode, ParamSet
from antenna_es.nodes.qos import LATCHED_QOS, LOCKSTEP_QOS
from antenna_es.nodes.rclpy_private import FastTake, raw_publisher, service_executor
from antenna_es.nodes.runtime import (
    LOCKSTEP_SERVICE_PERIOD,
    Stopper,
    WallRate,
    exit_process,
    readers_short,
    run_node,
    set_rt_priority,
    split_seconds,
    stamp_from_seconds,
    wait_until_ready,
)
from antenna_es.nodes.specs import PLANT_SIMULATOR as PARAMS
from antenna_es.nodes.specs import plant_check, plant_from, power_from, receiver_from
from antenna_es.nodes.wire import JointStateWire, StampedPower, pack_float64, read_pair


class PlantSimulator(ParamNode):
    def __init__(self, stopper: Stopper) -> None:
        super().__init__('plant_simulator')
        self.params = ParamSet(self, PARAMS, check=self._check, apply=self._apply)
        v = self.params.values
        self.mode = v['mode']
        self.rtf = float(v['real_time_factor'])
        self.duration = float(v['duration'])
        self.sim = PlantSimulation(plant_from(v), power_from(v), v['sample_rate_hz'],
                                   v['physics_rate_hz'], v['initial_position'], v['initial_velocity'], v['seed'],
                                   receiver_from(v))
        self.n_total = int(round(self.duration * self.sim.rate_hz)) if self.duration > 0 else None
        self.commands = self.bad_commands = self.timeouts = 0
        self.rt = RealtimeLoop(self.sim, self.rtf)    # realtime pacing, held torques, late periods
        self._diag_last: tuple[float, int, int] | None = None     # (wall, k, bad_commands) at the last status
        self.state = 'starting'
        self.wall_start: float | None = None       # monotonic, first sample .. last
        self.wall_end: float | None = None
        self.stamp_sim = self.mode == 'lockstep' or bool(v['publish_clock'])
        self.clock_every = int(v['clock_every'])
        if v['publish_clock'] and self.get_parameter('use_sim_time').value:
            self.get_logger().warning('use_sim_time is true while this node publishes /clock: its clock follows it')
        self.power_pub = self.create_publisher(Float64, '/received_power', LOCKSTEP_QOS)
        self.js_pub = self.create_publisher(JointState, '/joint_states', LOCKSTEP_QOS)
        self.stamped = StampedPower(self, LOCKSTEP_QOS, self.stamp_sim, self.rtf) if v['publish_stamped'] else None
        self._send_power = raw_publisher(self.power_pub)     # CDR bytes, per sample (nodes.wire)
        self._send_js = raw_publisher(self.js_pub)
        self._trace = _trace.from_env('plant_simulator')
        self.clock_pub = self.create_publisher(Clock, '/clock', LOCKSTEP_QOS) if v['publish_clock'] else None
        self.cmd_sub = self.create_subscription(Float64MultiArray, '/effort_controller/commands',
                                                self.on_command, LOCKSTEP_QOS, raw=True)
        self.dir_sub = self.create_subscription(Vector3Stamped, '/signal_source/direction', self.on_direction,
                                                LATCHED_QOS)
        self.level_sub = self.create_subscription(Float64, '/signal_source/level', self.on_level, LATCHED_QOS)
        self.guard = self.create_guard_condition(lambda: None)
        stopper.attach(self.guard)
        self.clock_msg = Clock()
        self.sync = (SourceSync(self, self.clock_pub, self.dir_sub, self.level_sub, self.guard, self.on_direction,
                                self.on_level) if v['source_sync'] else None)
        self.js_wire = JointStateWire(list(v['joints']))    # published as CDR bytes (nodes.wire)
        self.diag = Diagnostics(self, self._status)
        th = v['initial_position']
        self.get_logger().info(
            f'{self.sim.plant.model} plant, {self.mode} at {self.sim.rate_hz:g} Hz (RK4 {v["physics_rate_hz"]:g} Hz), '
            f'power model {self.sim.power.model} (noise_std {self.sim.power.noise_std:g}, seed {v["seed"]}); '
            f'θ0 = ({th[0]:.4f}, {th[1]:.4f}) rad{f", duration {self.duration:g} s" if self.n_total else ""}')

    # -- parameters -------------------------------------------------------
    def _check(self, changes: dict[str, Any], v: dict[str, Any]) -> str | None:
        return plant_check(v)

    def _apply(self, changes: dict[str, Any]) -> None:
        if 'power.noise_std' in changes:
            self.sim.power = replace(self.sim.power, noise_std=float(changes['power.noise_std']))
        if 'paused' in changes and not changes['paused'] and self.mode == 'realtime':
            self.rt.restart(time.monotonic())

    # -- inputs ---------------------------------------------------------------
    def on_command(self, raw: bytes) -> None:
        if self._trace is not None:
            self._trace.mark(_trace.TAKEN, self.sim.k)
        self.commands += 1
        data = read_pair(raw)          # the CDR of [τ1, τ2]; any other layout through rclpy
        if data is None:
            data = deserialize_message(raw, Float64MultiArray).data
        hold = self.sim.hold if self.mode == 'lockstep' else lambda *tau: self.rt.command(time.monotonic(), *tau)
        if len(data) != 2 or not hold(float(data[0]), float(data[1])):
            self.bad_commands += 1
            self.get_logger().warning(
                f'{self.cmd_sub.topic_name}: {list(data)!r} is not two finite torques [τ1, τ2]; rejected, '
                f'holding the last valid torque {list(self.sim.torque)!r} ({self.bad_commands} rejected so far)',
                throttle_duration_sec=5.0)

    def on_direction(self, msg: Vector3Stamped) -> None:
        first = not self.sim.has_source
        taken, note = self.sim.set_source([msg.vector.x, msg.vector.y, msg.vector.z])
        if note:
            self.get_logger().warning(f'{self.dir_sub.topic_name}: {note}', throttle_duration_sec=5.0)
        if not taken:
            return
        if self.sync is not None:
            self.sync.took_direction(msg.header.stamp)
        if first:
            self.get_logger().info(f'source direction ({msg.vector.x:.4f}, {msg.vector.y:.4f}, {msg.vector.z:.4f})')

    def on_level(self, msg: Float64) -> None:
        counted, note = self.sim.set_level(float(msg.data))
        if counted and self.sync is not None:
            self.sync.took_level()
        if note:
            self.get_logger().warning(f'{self.level_sub.topic_name}: {note}', throttle_duration_sec=30.0)

    # -- one sample -----------------------------------------------------------
    def publish_sample(self) -> None:
        """Sample k: power first (in lockstep the controller waits for it), then /clock and joint states."""
        sim = self.sim
        p = sim.measure()
        if p is not None and (sim.fresh or self.mode == 'lockstep'):    # (lockstep: the held report, each k)
            payload = pack_float64(p)
            if self._trace is None:
                self._send_power(payload)
            else:
                self._trace.send(self._send_power, payload, sim.k)
            if self.stamped is not None:
                self.stamped.publish(p, sim.measured_at, sim.t)
        if self.clock_pub is not None and self.sync is None and sim.k % self.clock_every == 0:
            stamp_from_seconds(self.clock_msg.clock, sim.t)      # (source_sync: sent before the wait)
            self.clock_pub.publish(self.clock_msg)
        sec, nanosec = split_seconds(sim.t) if self.stamp_sim else self.get_clock().now().seconds_nanoseconds()
        self._send_js(self.js_wire.pack(sec, nanosec, sim.traj.positions(), sim.traj.velocities(), sim.torque))

    @property
    def done(self) -> bool:
        return self.n_total is not None and self.sim.k >= self.n_total

    # -- main loops -----------------------------------------------------------
    def run(self, executor: Any, stopper: Stopper) -> None:
        if self.mode == 'lockstep':
            wait_until_ready(executor, stopper, self._missing, self.get_logger(), self.params['startup_timeout'],
                             what='lockstep waiting for')
            self._run_lockstep(executor, stopper)
        else:
            self._run_realtime(executor, stopper)
        if self.done:
            self._finish()

    def _missing(self) -> list[str]:
        self.state = 'waiting for peers'
        missing = [] if self.sim.has_source else [f'the source direction on {self.dir_sub.topic_name}']
        if self.power_pub.get_subscription_count() == 0:
            missing.append(f'a subscriber of {self.power_pub.topic_name} (es_controller trigger:=sample)')
        if self.cmd_sub.get_publisher_count() == 0:
            missing.append(f'a publisher of {self.cmd_sub.topic_name}')
        missing += [f'{want} readers matched on {topic} (wait_subscribers; {have} so far)'
                    for topic, want, have in readers_short(zip((self.power_pub, self.js_pub),
                                                               self.params['wait_subscribers']))]
        return missing + (self.sync.missing() if self.sync is not None else [])

    def _hold_while_paused(self, executor: Any, stopper: Stopper) -> None:
        if not self.params['paused']:
            return
        self.state = 'paused'
        self.get_logger().info(f'paused at t = {self.sim.t:.3f} s (set paused:=false to go on)')
        paused_at = time.monotonic()
        while self.params['paused'] and not stopper.stopped:
            executor.spin_once(timeout_sec=0.05)
        if self.wall_start is not None:
            self.wall_start += time.monotonic() - paused_at
        self.state = 'running'

    def _start(self) -> None:
        self.state, self.wall_start = 'running', time.monotonic()
        self.get_logger().info(f'{self.mode} stepping')

    def _run_lockstep(self, executor: Any, stopper: Stopper) -> None:
        fast = FastTake(self, self.cmd_sub, self.guard, executor, self.params['busy_wait'])
        slow = WallRate(LOCKSTEP_SERVICE_PERIOD)
        self._hold_while_paused(executor, stopper)
        if not writers_matched(self, [self.power_pub, self.js_pub], executor, stopper, self.params['startup_timeout']) \
                and not stopper.stopped:
            self.get_logger().warning('stepping although not every subscriber of the power and joint-state topics '
                                      'is matched yet: it may miss the first samples')
        self._start()
        offset = self.commands                      # commands that came before stepping answer nothing
        # per sample: power out, what the controller does not wait for (joint states, /clock, the
        # executor, a pause) while it computes, the wait for τ_k, the RK4 steps
        while not stopper.stopped and not self.done:
            if self.sync is not None and not self.sync.sync(self.sim.t, executor, stopper,
                                                            self.params['lockstep_timeout']):
                self.get_logger().warning(
                    f'no source direction and level for t = {self.sim.t:.3f} s within '
                    f'{self.params["lockstep_timeout"]:g} s (lockstep_timeout; is signal_source running with '
                    f'publish_on_clock:=true?); using the latest ({self.sync.timeouts} so far)',
                    throttle_duration_sec=2.0)
            self.publish_sample()
            if slow.due():
                service_executor(executor)
                self._hold_while_paused(executor, stopper)
            wanted = offset + self.sim.k + 1        # commands so far once τ_k has arrived
            if not take_until(fast, self.on_command, lambda wanted=wanted: self.commands >= wanted,
                              self.params['lockstep_timeout'], stopper, executor):
                self.timeouts += 1
                self.get_logger().warning(
                    f'no command for sample {self.sim.k} (t = {self.sim.t:.3f} s) within '
                    f'{self.params["lockstep_timeout"]:g} s (lockstep_timeout); holding the last torque '
                    f'({self.timeouts} timeouts so far)', throttle_duration_sec=2.0)
            if stopper.stopped:
                break
            self.sim.step()
        self.wall_end = time.monotonic()

    def _run_realtime(self, executor: Any, stopper: Stopper) -> None:
        self.rt.scheduling = set_rt_priority(self.get_logger(), int(self.params['rt_priority']), 'realtime loop')
        self._hold_while_paused(executor, stopper)
        self._start()
        rt, clock, slow = self.rt, time.monotonic, WallRate(LOCKSTEP_SERVICE_PERIOD)
        fast = FastTake(self, self.cmd_sub, self.guard, executor)      # waits sleep: never a spin under SCHED_FIFO
        rt.restart(clock())
        self.publish_sample()
        while not stopper.stopped and not self.done:
            rt.advance(clock, self.publish_sample, self.n_total, self.get_logger().warning)   # the periods due
            if slow.due():                  # the executor's turn just after a sample, not at the next one's time
                service_executor(executor)
                self._hold_while_paused(executor, stopper)          # (unpausing restarts the schedule: _apply)
            take_until(fast, self.on_command, lambda: rt.due(clock()) > 0, min(rt.wait(clock()), 0.05), stopper)
        self.wall_end = clock()

    def _finish(self) -> None:
        self.state = 'finished'
        self.diag.publish()
        for pub in (self.power_pub, self.js_pub, self.clock_pub, self.diag.pub):
            if pub is not None:
                pub.wait_for_all_acked(Duration(seconds=2.0))
        _, _, v = self._status()
        self.get_logger().info(f'finished: {v["samples"]} samples, {v["sim_time"]} s simulated in '
                               f'{v["wall_time_s"]} s wall (real-time factor {v["real_time_factor"]}), '
                               f'{self.commands} commands, {self.timeouts} timeouts')

    # -- diagnostics ----------------------------------------------------------
    def _status(self) -> tuple[int, str, dict[str, Any]]:
        now, k, sync_timeouts = time.monotonic(), self.sim.k, self.sync.timeouts if self.sync else 0
        wall = None if self.wall_start is None else (self.wall_end or now) - self.wall_start
        last = self._diag_last or ((self.wall_start, 0, 0) if self.wall_start is not None else None)
        self._diag_last = (now, k, self.bad_commands)            # the rate and rejections: since the last status
        rate = (k - last[1]) / (now - last[0]) if last is not None and now > last[0] else None
        rejected = self.bad_commands - (last[2] if last is not None else 0)
        late, rt_values = self.rt.status()          # late and skipped periods (realtime)
        values = {'mode': self.mode, 'state': self.state, 'sim_time': f'{self.sim.t:.6f}', 'samples': k,
                  'commands_received': self.commands, 'commands_rejected': self.bad_commands,
                  'lockstep_timeouts': self.timeouts,
                  'source_timeouts': sync_timeouts, 'duration': self.duration, 'beacon_db': f'{self.sim.beacon_db:.3f}',
                  'achieved_rate_hz': 'n/a' if rate is None else f'{rate:.1f}',
                  'wall_time_s': 'n/a' if wall is None else f'{wall:.6f}',
                  'real_time_factor': f'{self.sim.t / wall:.3f}' if wall else 'n/a', **rt_values}
        for bad, message in ((self.state == 'waiting for peers', lambda: 'waiting for ' + ', '.join(self._missing())),
                             (rejected, lambda: f'{rejected} invalid command(s) rejected in the last period (not two '
                                                f'finite torques); holding the last valid torque'),
                             (self.timeouts, lambda: f'{self.timeouts} lockstep timeouts'),
                             (sync_timeouts, lambda: f'{sync_timeouts} source-sync timeouts'), (late, lambda: late),
                             (not self.sim.has_source, lambda: 'no source direction yet: no power published')):
            if bad:
                return Diagnostics.WARN, message(), values
        return Diagnostics.OK, self.state, values


def main(args: list[str] | None = None) -> None:
    exit_process(run_node(PlantSimulator, args))


if __name__ == '__main__':
    sys.exit(main())
