"""``plant_simulator``: the antenna (eq. (EL) or the rigid gimbal) and its receiver, as a ROS 2 node.

The model is :class:`antenna_es.core.simulator.PlantSimulation`; this node
holds the latest torque command (``/effort_controller/commands``, ``[τ1, τ2]``;
anything but two finite torques is rejected, counted and warned about) and, at
the sample rate, publishes ``/received_power`` (std_msgs/Float64) for the
current source direction (``/signal_source/direction``) and beacon level
(``/signal_source/level``, dB; <= −1000 dB: no signal), ``/joint_states``
(θ, θ̇, the held effort) and, with ``publish_clock``, ``/clock``.

``mode``: ``lockstep`` publishes p_k, waits for the controller's τ_k (at most
``lockstep_timeout``; then the last torque is held, with a warning) and
integrates one period: :func:`antenna_es.core.loop.simulate`'s loop, as fast
as the round trip goes, once its peers are there and ``paused`` is false;
``source_sync`` also waits for the source's direction and level of t_k.
``realtime`` is paced by the wall clock times ``real_time_factor``.  It stops
by itself (exit 0) after ``duration`` s of simulated time and then publishes a
last ``/diagnostics`` status (state 'finished', with ``wall_time_s`` from the
first sample to the last).  Parameters: docs/nodes.md.
"""
from __future__ import annotations

import sys
import time
from dataclasses import fields, replace
from typing import Any

import numpy as np
from geometry_msgs.msg import Vector3Stamped
from rclpy.duration import Duration
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

from antenna_es.core.plant import MODELS, PlantParams, initial_state
from antenna_es.core.power import POWER_MODELS, PowerParams
from antenna_es.core.scenario import Scenario
from antenna_es.core.simulator import Diverged, PlantSimulation
from antenna_es.core.timing import sample_time
from antenna_es.errors import ConfigError
from antenna_es.nodes import _trace
from antenna_es.nodes.diagnostics import Diagnostics
from antenna_es.nodes.params import Param, ParamNode, ParamSet, check_config
from antenna_es.nodes.qos import LATCHED_QOS, LOCKSTEP_QOS
from antenna_es.nodes.rclpy_private import FastTake, drain, raw_publisher, service_executor, wait_any
from antenna_es.nodes.runtime import (LOCKSTEP_SERVICE_PERIOD, NodeError, Stopper, WallRate, readers_short,
                                      run_node, split_seconds, stamp_from_seconds, wait_until_ready)
from antenna_es.nodes.wire import JointStateWire, pack_float64, read_pair

_P = PlantParams()
_S = Scenario()
_POWER_TEXT = {
    'p_ref': ('paper model: p = p_ref − h', 'paper units'),
    'offset': ('paper model: constant of h = ½|θ − θd|² + offset', 'paper units'),
    'peak_dbm': ('gaussian/airy: power on boresight', 'dBm'),
    'beamwidth': ('gaussian/airy: half-power beamwidth θ3dB', 'rad'),
    'floor_dbm': ('receiver noise floor (added in linear power)', 'dBm'),
    'noise_std': ('measurement noise standard deviation (live)', 'power unit'),
    'quantization_db': ('receiver reading step, dB patterns (0: none)', 'dB'),
    'dish_diameter': ('dish diameter D; with frequency_hz sets beamwidth = 70 λ/D deg (0: use beamwidth)', 'm'),
    'frequency_hz': ('carrier frequency; with dish_diameter sets beamwidth (0: use beamwidth)', 'Hz'),
}
#: PowerParams fields that are None when not set; their parameter is 0.0 then.
_POWER_OPTIONAL = ('dish_diameter', 'frequency_hz')


def _power_params() -> list[Param]:
    """One ``power.<field>`` parameter per number field of :class:`PowerParams`."""
    out = [Param('power.model', PowerParams().model, 'received-power model', choices=POWER_MODELS)]
    d = PowerParams()
    for f in fields(PowerParams):
        value = getattr(d, f.name)
        if value is None and f.name in _POWER_OPTIONAL:
            value = 0.0
        if f.name == 'model' or isinstance(value, bool) or not isinstance(value, (int, float)):
            continue
        text, unit = _POWER_TEXT.get(f.name, (f'PowerParams.{f.name} (antenna_es.core.power)', ''))
        live = f.name == 'noise_std'
        low = 0.0 if f.name in ('noise_std', 'quantization_db', *_POWER_OPTIONAL) else None
        out.append(Param(f'power.{f.name}', float(value), text, unit, read_only=not live, low=low,
                         low_open=False))
    return out


PARAMS = [
    Param('model', _P.model, 'plant model: paper = eq. (EL) of the paper, rigid = 2-DOF gimbal Lagrangian',
          choices=MODELS),
    Param('inertia', list(_P.inertia), 'principal moments (Ix, Iy, Iz)', 'kg·m²', low=0.0, low_open=True,
          length=3),
    Param('damping', list(_P.damping), 'viscous damping (d1 about j, d2 about K)', 'N·m·s/rad', low=0.0,
          length=2),
    Param('physics_rate_hz', float(_S.physics_rate_hz), 'RK4 step rate (a whole multiple of sample_rate_hz)',
          'Hz', low=0.0, low_open=True),
    Param('sample_rate_hz', float(_S.rate_hz), 'rate of /joint_states, /received_power and /clock (the '
          'control period in lockstep)', 'Hz', low=0.0, low_open=True),
    Param('initial_position', list(_S.initial_position), 'initial joint angles (θ1 tilt, θ2 azimuth)', 'rad',
          length=2),
    Param('initial_velocity', list(_S.initial_velocity), 'initial joint rates', 'rad/s', length=2),
    Param('joints', ['tilt', 'azimuth'], 'joint names in /joint_states (θ1, θ2)', length=2),
    *_power_params(),
    Param('seed', int(_S.seed), 'seed of the measurement-noise generator', low=0, high=2 ** 63 - 1),
    Param('mode', 'lockstep', 'lockstep: step when the controller answered; realtime: wall-clock paced',
          choices=('lockstep', 'realtime')),
    Param('real_time_factor', 1.0, 'realtime mode: simulated seconds per wall second', low=0.0, low_open=True),
    Param('lockstep_timeout', 1.0, 'lockstep: longest wait for the command of a sample, then the last '
          'torque is held (warning)', 's', read_only=False, low=0.0, low_open=True),
    Param('startup_timeout', 30.0, 'lockstep: longest wait for the controller and the source direction', 's',
          low=0.0, low_open=True),
    Param('duration', 0.0, 'simulated time after which the node stops and exits 0 (0: run until stopped)',
          's', low=0.0),
    Param('publish_clock', False, 'publish /clock (sim time master for nodes with use_sim_time)'),
    Param('clock_every', 1, 'publish /clock on every n-th sample only (1: every sample). Each /clock message '
          'wakes every node with use_sim_time; in lockstep the controller keeps time by the sample count, so '
          'fewer ticks cost nothing there. Sim-time timers then advance in steps of n samples',
          'samples', low=1, high=1000),
    Param('busy_wait', 0.0, 'lockstep: poll for the command this long before sleeping (keeps the CPU warm '
          'at the cost of a busy core; 0: always sleep)', 's', low=0.0, high=0.01),
    Param('paused', False, 'hold the simulation (no stepping, sim time frozen) until set false',
          read_only=False),
    Param('wait_subscribers', [0, 0], 'lockstep: before the first sample, also wait until this many readers '
          'are matched on /received_power and on /joint_states (antenna-es run: the controller and the '
          'recorder), so none misses the first volatile samples', 'readers', low=0, length=2),
    Param('source_sync', False, 'lockstep: before sample k publish /clock t_k and wait for the source\'s '
          'direction and level of t_k (signal_source publish_on_clock); needs publish_clock'),
]
#: realtime: a late wake-up steps at most this many periods back to back; beyond that the schedule
#: is reset (a gimbal never "bursts": one torque held for many periods is not what was commanded)
CATCH_UP_MAX = 2
LAG_RESET_PERIODS = 2


class PlantSimulator(ParamNode):
    def __init__(self, stopper: Stopper) -> None:
        super().__init__('plant_simulator')
        self.params = ParamSet(self, PARAMS, check=self._check, apply=self._apply)
        v = self.params.values
        self.mode = v['mode']
        self.rtf = float(v['real_time_factor'])
        self.duration = float(v['duration'])
        self.sim = PlantSimulation(self._plant_params(v), self._power_config(v), v['sample_rate_hz'],
                                   v['physics_rate_hz'], v['initial_position'], v['initial_velocity'], v['seed'])
        self.n_total = int(round(self.duration * self.sim.rate_hz)) if self.duration > 0 else None
        self.source_sync = bool(v['source_sync'])
        self.dir_stamp: tuple[int, int] | None = None
        self.dir_count = self.level_count = 0
        self.commands = self.bad_commands = 0
        self.timeouts = self.source_timeouts = 0
        self.schedule_resets = 0      # realtime: times simulated time fell behind the wall clock
        self._diag_last: tuple[float, int, int] | None = None     # (wall, k, bad_commands) at the last status
        self.state = 'starting'
        self.wall_start: float | None = None
        self.wall_end: float | None = None
        self.stamp_sim = self.mode == 'lockstep' or bool(v['publish_clock'])
        self.clock_every = int(v['clock_every'])
        if self.source_sync and self.clock_every != 1:
            raise ConfigError(f'clock_every {self.clock_every} with source_sync: the source is synchronised on '
                              f'every /clock tick; allowed: clock_every 1 with source_sync true')
        if v['publish_clock'] and self.get_parameter('use_sim_time').value:
            self.get_logger().warning('use_sim_time is true while this node publishes /clock: its own '
                                      'clock follows the /clock it publishes')
        self.power_pub = self.create_publisher(Float64, '/received_power', LOCKSTEP_QOS)
        self.js_pub = self.create_publisher(JointState, '/joint_states', LOCKSTEP_QOS)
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
        self.js_wire = JointStateWire(list(v['joints']))    # published as CDR bytes (nodes.wire)
        self.diag = Diagnostics(self, self._status)
        th = v['initial_position']
        self.get_logger().info(
            f'{self.sim.plant.model} plant, {self.mode}{f" x{self.rtf:g}" if self.mode == "realtime" else ""}: '
            f'{self.cmd_sub.topic_name} + {self.dir_sub.topic_name} -> {self.js_pub.topic_name}, '
            f'{self.power_pub.topic_name}{", " + self.clock_pub.topic_name if self.clock_pub else ""} at '
            f'{self.sim.rate_hz:g} Hz (RK4 {v["physics_rate_hz"]:g} Hz); power model {self.sim.power.model}, '
            f'noise_std {self.sim.power.noise_std:g}, seed {v["seed"]}; θ0 = ({th[0]:.4f}, {th[1]:.4f}) rad'
            f'{f", duration {self.duration:g} s" if self.n_total else ""}')

    # -- parameters -------------------------------------------------------
    @staticmethod
    def _plant_params(v: dict[str, Any]) -> PlantParams:
        return PlantParams(model=v['model'], inertia=tuple(v['inertia']), damping=tuple(v['damping']))

    @staticmethod
    def _power_config(v: dict[str, Any]) -> PowerParams:
        kwargs = {k[len('power.'):]: val for k, val in v.items() if k.startswith('power.')}
        for name in _POWER_OPTIONAL:
            if kwargs.get(name) == 0.0:
                kwargs[name] = None
        return PowerParams(**kwargs)

    def _check(self, changes: dict[str, Any], v: dict[str, Any]) -> str | None:
        ratio = v['physics_rate_hz'] / v['sample_rate_hz']
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            return (f"parameter 'physics_rate_hz' ({v['physics_rate_hz']:g}) must be a whole multiple of "
                    f"'sample_rate_hz' ({v['sample_rate_hz']:g})")
        if len(set(v['joints'])) != 2:
            return f"parameter 'joints' = {v['joints']!r}: two different names are needed"
        if v['source_sync'] and (v['mode'] != 'lockstep' or not v['publish_clock']):
            return ("parameter 'source_sync' = true needs mode:=lockstep and publish_clock:=true (the plant "
                    "drives the source with its /clock ticks)")
        return (check_config(lambda: self._plant_params(v)) or check_config(lambda: self._power_config(v))
                or check_config(lambda: initial_state(PlantParams(), np.asarray(v['initial_position']),
                                                      np.asarray(v['initial_velocity']))))

    def _apply(self, changes: dict[str, Any]) -> None:
        if 'power.noise_std' in changes:
            self.sim.power = replace(self.sim.power, noise_std=float(changes['power.noise_std']))
        if 'paused' in changes and not changes['paused'] and self.mode == 'realtime':
            self._resync()

    # -- inputs ---------------------------------------------------------------
    def on_command(self, raw: bytes) -> None:
        if self._trace is not None:
            self._trace.mark(_trace.TAKEN, self.sim.k)
        self.commands += 1
        data = read_pair(raw)          # the CDR of [τ1, τ2]; any other layout through rclpy
        if data is None:
            data = deserialize_message(raw, Float64MultiArray).data
        if len(data) != 2 or not self.sim.hold(float(data[0]), float(data[1])):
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
        self.dir_stamp = (msg.header.stamp.sec, msg.header.stamp.nanosec)
        self.dir_count += 1
        if first:
            self.get_logger().info(f'source direction ({msg.vector.x:.4f}, {msg.vector.y:.4f}, {msg.vector.z:.4f})')

    def on_level(self, msg: Float64) -> None:
        counted, note = self.sim.set_level(float(msg.data))
        self.level_count += counted
        if note:
            self.get_logger().warning(f'{self.level_sub.topic_name}: {note}', throttle_duration_sec=30.0)

    def _sync_source(self, executor: Any, stopper: Stopper) -> None:
        """source_sync: publish /clock t_k, wait for the source's direction (stamped t_k) and level."""
        stamp_from_seconds(self.clock_msg.clock, self.sim.t)
        want = (self.clock_msg.clock.sec, self.clock_msg.clock.nanosec)
        n_dir, n_level = self.dir_count, self.level_count
        start = time.monotonic()
        deadline, resend = start + self.params['lockstep_timeout'], start + 0.1
        self.clock_pub.publish(self.clock_msg)
        while not stopper.stopped:
            if self.dir_count > n_dir and self.dir_stamp == want and self.level_count > n_level:
                return
            now = time.monotonic()
            if now > deadline:
                self.source_timeouts += 1
                self.get_logger().warning(
                    f'no source direction and level for t = {self.sim.t:.3f} s within '
                    f'{self.params["lockstep_timeout"]:g} s (lockstep_timeout; is signal_source running with '
                    f'publish_on_clock:=true?); using the latest ({self.source_timeouts} so far)',
                    throttle_duration_sec=2.0)
                return
            if now > resend:                       # a tick lost before the source's /clock reader matched
                self.clock_pub.publish(self.clock_msg)
                resend = now + 0.1
                service_executor(executor)
            wait_any(self, [self.level_sub, self.dir_sub], self.guard, 0.02, executor)
            drain(self.level_sub, self.on_level)
            drain(self.dir_sub, self.on_direction)

    # -- one sample -----------------------------------------------------------
    def publish_sample(self) -> None:
        """Sample k: power first (in lockstep the controller waits for it), then /clock and joint states."""
        p = self.sim.measure()
        if p is not None:
            payload = pack_float64(p)
            if self._trace is None:
                self._send_power(payload)
            else:
                self._trace.send(self._send_power, payload, self.sim.k)
        sim = self.sim
        if self.clock_pub is not None and not self.source_sync and sim.k % self.clock_every == 0:
            stamp_from_seconds(self.clock_msg.clock, sim.t)      # (source_sync: sent before the wait)
            self.clock_pub.publish(self.clock_msg)
        sec, nanosec = split_seconds(sim.t) if self.stamp_sim else self.get_clock().now().seconds_nanoseconds()
        self._send_js(self.js_wire.pack(sec, nanosec, sim.traj.positions(), sim.traj.velocities(), sim.torque))

    def integrate(self) -> None:
        try:
            self.sim.step()
        except Diverged as exc:
            raise NodeError(str(exc)) from None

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
        missing = []
        if not self.sim.has_source:
            missing.append(f'the source direction on {self.dir_sub.topic_name}')
        if self.power_pub.get_subscription_count() == 0:
            missing.append(f'a subscriber of {self.power_pub.topic_name} (es_controller trigger:=sample)')
        if self.cmd_sub.get_publisher_count() == 0:
            missing.append(f'a publisher of {self.cmd_sub.topic_name}')
        missing += [f'{want} readers matched on {topic} (wait_subscribers; {have} so far)'
                    for topic, want, have in readers_short(zip((self.power_pub, self.js_pub),
                                                               self.params['wait_subscribers']))]
        if self.source_sync:
            sources = {(i.node_namespace, i.node_name)
                       for i in self.get_publishers_info_by_topic(self.dir_sub.topic_name)}
            clocked = {(i.node_namespace, i.node_name)
                       for i in self.get_subscriptions_info_by_topic(self.clock_pub.topic_name)}
            if not sources & clocked:
                missing.append(f'the source subscribed to {self.clock_pub.topic_name} (source_sync: '
                               f'signal_source publish_on_clock:=true)')
        return missing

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
        self.state = 'running'
        self.wall_start = time.monotonic()
        self.get_logger().info(f'{self.mode} stepping')

    def _run_lockstep(self, executor: Any, stopper: Stopper) -> None:
        fast = FastTake(self, self.cmd_sub, self.guard, executor, self.params['busy_wait'])
        slow = WallRate(LOCKSTEP_SERVICE_PERIOD)
        self._hold_while_paused(executor, stopper)
        self._wait_matched(executor, stopper)
        self._start()
        offset = self.commands                      # commands that came before stepping answer nothing
        # per sample: power out, what the controller does not wait for (joint states, /clock, the
        # executor, a pause) while it computes, the wait for τ_k, the RK4 steps
        while not stopper.stopped and not self.done:
            if self.source_sync:
                self._sync_source(executor, stopper)
            self.publish_sample()
            if slow.due():
                service_executor(executor)
                self._hold_while_paused(executor, stopper)
            wanted = offset + self.sim.k + 1        # commands so far once τ_k has arrived
            deadline = None
            while self.commands < wanted and not stopper.stopped:
                msg = fast.take(0.02)
                if msg is not None:
                    self.on_command(msg)
                    continue
                if deadline is None:                # first empty take: the wait began about 0.02 s ago
                    deadline = time.monotonic() + self.params['lockstep_timeout'] - 0.02
                if time.monotonic() > deadline:
                    self.timeouts += 1
                    self.get_logger().warning(
                        f'no command for sample {self.sim.k} (t = {self.sim.t:.3f} s) within '
                        f'{self.params["lockstep_timeout"]:g} s (lockstep_timeout); holding the last torque '
                        f'({self.timeouts} timeouts so far)', throttle_duration_sec=2.0)
                    break
                service_executor(executor)
            if stopper.stopped:
                break
            self.integrate()
        self.wall_end = time.monotonic()

    def _wait_matched(self, executor: Any, stopper: Stopper) -> None:
        """Before the first sample, until the writers have matched every subscriber the graph shows on
        /received_power and /joint_states (volatile topics: a late match misses the first samples)."""
        deadline = time.monotonic() + self.params['startup_timeout']
        while not stopper.stopped and time.monotonic() < deadline:
            if all(pub.get_subscription_count() >= self.count_subscribers(pub.topic_name)
                   for pub in (self.power_pub, self.js_pub)):
                return
            executor.spin_once(timeout_sec=0.01)
        if not stopper.stopped:
            self.get_logger().warning('stepping although not every subscriber of the power and joint-state '
                                      'topics is matched yet: it may miss the first samples')

    def _resync(self) -> None:
        self._wall0 = time.monotonic()
        self._sim0 = self.sim.t

    def _run_realtime(self, executor: Any, stopper: Stopper) -> None:
        self._hold_while_paused(executor, stopper)
        self._start()
        self._resync()
        self.publish_sample()
        warned = False
        sim = self.sim
        while not stopper.stopped and not self.done:
            if self.params['paused']:
                self._hold_while_paused(executor, stopper)
                self._resync()
                continue
            due = self._sim0 + self.rtf * (time.monotonic() - self._wall0)
            stepped = 0
            while sample_time(sim.k + 1, sim.rate_hz) <= due and stepped < CATCH_UP_MAX and not self.done:
                self.integrate()
                if not self.done:
                    self.publish_sample()
                stepped += 1
            if due - sim.t > LAG_RESET_PERIODS / sim.rate_hz:
                if not warned:
                    self.get_logger().warning(f'cannot keep real_time_factor {self.rtf:g}: '
                                              f'{(due - sim.t) * 1e3:.1f} ms behind; simulated time '
                                              f'falls behind the wall clock (schedule reset, no burst stepping)')
                    warned = True
                self.schedule_resets += 1
                self._resync()
            wait = (sample_time(sim.k + 1, sim.rate_hz) - due) / self.rtf
            executor.spin_once(timeout_sec=min(max(wait, 0.0), 0.05))
        self.wall_end = time.monotonic()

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
        now = time.monotonic()
        wall = None if self.wall_start is None else (self.wall_end or now) - self.wall_start
        rtf = self.sim.t / wall if wall else None
        last = self._diag_last
        if last is None and self.wall_start is not None:
            last = (self.wall_start, 0, 0)                   # first status: since stepping began
        self._diag_last = (now, self.sim.k, self.bad_commands)
        rate = (self.sim.k - last[1]) / (now - last[0]) if last is not None and now > last[0] else None
        rejected_now = self.bad_commands - last[2] if last is not None else self.bad_commands
        values = {'mode': self.mode, 'state': self.state, 'sim_time': f'{self.sim.t:.6f}', 'samples': self.sim.k,
                  'commands_received': self.commands, 'commands_rejected': self.bad_commands,
                  'lockstep_timeouts': self.timeouts, 'schedule_resets': self.schedule_resets,
                  'source_timeouts': self.source_timeouts,
                  'achieved_rate_hz': f'{rate:.1f}' if rate is not None else 'n/a', 'duration': self.duration,
                  'beacon_db': f'{self.sim.beacon_db:.3f}',
                  'wall_time_s': f'{wall:.6f}' if wall is not None else 'n/a',
                  'real_time_factor': f'{rtf:.3f}' if rtf is not None else 'n/a'}
        if self.state == 'waiting for peers':
            return Diagnostics.WARN, 'waiting for ' + ', '.join(self._missing()), values
        if rejected_now:
            return (Diagnostics.WARN, f'{rejected_now} invalid command(s) rejected in the last period (not two '
                    f'finite torques); holding the last valid torque', values)
        if self.timeouts:
            return Diagnostics.WARN, f'{self.timeouts} lockstep timeouts', values
        if self.source_timeouts:
            return Diagnostics.WARN, f'{self.source_timeouts} source-sync timeouts', values
        if not self.sim.has_source:
            return Diagnostics.WARN, 'no source direction yet: no power published', values
        return Diagnostics.OK, self.state, values


def main(args: list[str] | None = None) -> int:
    return run_node(PlantSimulator, args)


if __name__ == '__main__':
    sys.exit(main())
