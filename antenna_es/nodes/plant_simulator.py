"""``plant_simulator``: the antenna (eq. (EL) or the rigid gimbal) and its receiver, as a ROS 2 node.

Integrates :func:`antenna_es.core.plant.rk4_step_cm` with the latest torque
command held (``/effort_controller/commands``, std_msgs/Float64MultiArray
``[τ1, τ2]``) and, at the sample rate, publishes

* ``/received_power`` (std_msgs/Float64): :func:`antenna_es.core.power.received_power`
  (as :class:`~antenna_es.core.power.PowerMeter`, its scalar form)
  for the current source direction (``/signal_source/direction``,
  geometry_msgs/Vector3Stamped) and beacon level (``/signal_source/level``,
  std_msgs/Float64, dB; ≤ −1000 dB = a dropout, no signal: −inf dB, only the
  noise floor and noise remain), with optional seeded noise and quantisation;
* ``/joint_states`` (sensor_msgs/JointState): position θ, velocity θ̇ and the
  effort applied over the last period;
* ``/clock`` (rosgraph_msgs/Clock) when ``publish_clock`` (the SIL time master).

``mode``:
  ``lockstep``  sample k at t_k = k / sample_rate_hz: publish p_k, wait (at most
      ``lockstep_timeout`` s; then warn and hold the last torque) for the
      controller's answer τ_k (es_controller ``trigger:=sample``), integrate
      ``physics_rate_hz / sample_rate_hz`` RK4 steps with τ_k held, repeat: the
      loop of :func:`antenna_es.core.loop.simulate`, as fast as the round trip goes.
      Stepping starts once the controller (a subscriber of the power topic and a
      publisher of the command topic) and the source direction are there
      (``startup_timeout``) and ``paused`` is false.
      The source is the latest direction and level received: for a moving
      source that lags by the source's publish period (signal_source
      ``rate_hz``, on the sim clock) plus delivery.  ``source_sync:=true``
      removes the lag: before measuring sample k the plant publishes ``/clock``
      t_k and waits (at most ``lockstep_timeout``) for the direction and level
      the source publishes for that tick (signal_source ``publish_on_clock:=true``),
      so sample k uses the source of t_k exactly, as ``core.loop.simulate`` does.
  ``realtime``  paced by the wall clock times ``real_time_factor``; the torque is
      whatever arrived last.

A command that is not exactly two finite torques is invalid: rejected, counted
and warned about; the last valid torque stays held (it is never integrated).
``/diagnostics`` (1 Hz): OK, or WARN with the reason (waiting for peers,
lockstep timeouts, commands rejected in the last period, no source); keys
``commands_received``, ``commands_rejected``, ``lockstep_timeouts``,
``source_timeouts``, ``achieved_rate_hz`` (samples per wall second over the
last period), ``real_time_factor``, ``sim_time``, ``beacon_db``.

Stops by itself (exit 0) after ``duration`` s of simulated time (0: never).
"""
from __future__ import annotations

import math
import sys
import time
from dataclasses import fields, replace
from typing import Any

import numpy as np
from geometry_msgs.msg import Vector3Stamped
from rosgraph_msgs.msg import Clock
from rclpy.duration import Duration
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

from antenna_es.analysis.steptrace import TAKEN, StepTrace
from antenna_es.core.fastpath import PlantSample, plain_power
from antenna_es.core.loop import sample_time
from antenna_es.core.plant import MODELS, PlantParams, Trajectory, initial_state
from antenna_es.core.power import POWER_MODELS, PowerMeter, PowerParams
from antenna_es.core.scenario import Scenario
from antenna_es.errors import ConfigError
from antenna_es.nodes.signal_source import DROPOUT_DB
from antenna_es.nodes._common import (LOCKSTEP_SERVICE_PERIOD, SERVICE_PERIOD, drain, ParamNode, LATCHED_QOS, LOCKSTEP_QOS, Diagnostics, FastTake, NodeError, Param,
                                      ParamSet, Stopper, WallRate, check_config, readers_short, run_node, service_executor,
                                      split_seconds, stamp_from_seconds)
from antenna_es.nodes.wire import JointStateWire, pack_float64, raw_publisher, read_pair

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
    Param('step_trace', '', 'lockstep: write per-sample time marks (command taken, power send begun and '
          'returned; perf_counter_ns) to this .npy file on exit, to split a step with es_controller\'s '
          '(antenna_es.analysis.steptrace); empty: off'),
]
# realtime: a late wake-up may step this many sample periods back to back; beyond that the schedule
# is reset (simulated time falls behind the wall clock, counted and warned once).  A physical
# gimbal never "bursts": stepping many periods with one held torque applies the controller's
# command far longer than it was meant for (at 50 periods the dither torque was held for 100 ms)
# and drove the paper run unstable on a loaded machine.
CATCH_UP_MAX = 2
LAG_RESET_PERIODS = 2


class PlantSimulator(ParamNode):
    def __init__(self, stopper: Stopper) -> None:
        super().__init__('plant_simulator')
        self.params = ParamSet(self, PARAMS, check=self._check, apply=self._apply)
        v = self.params.values
        self.plant = self._plant_params(v)
        self.power = self._power_config(v)
        self.mode = v['mode']
        self.rate_hz = float(v['sample_rate_hz'])
        self.substeps = int(round(v['physics_rate_hz'] / self.rate_hz))
        self.dt = 1.0 / v['physics_rate_hz']
        self.rtf = float(v['real_time_factor'])
        self.duration = float(v['duration'])
        self.n_total = int(round(self.duration * self.rate_hz)) if self.duration > 0 else None
        theta0 = np.atleast_2d(np.asarray(v['initial_position'], dtype=float))
        x0 = initial_state(self.plant, theta0, np.atleast_2d(np.asarray(v['initial_velocity'], dtype=float)))
        self.traj = Trajectory(self.plant, x0[0])            # x (n, 1) component-major like core.loop
        self.tau = self.traj.tau                             # the held torque, (2, 1), stepped in place
        self.meter = PowerMeter(self.power)                  # received_power for one posture, scalar
        self.rng = np.random.default_rng(int(v['seed']))
        Trajectory(self.plant, x0[0]).step(self.dt, 1)       # load the compiled kernel now, not mid-run
        self.k = 0
        # lockstep, plain power model: each command stepped and measured in one call (core.fastpath)
        self.plain_sample = (PlantSample(self.plant, self.power, self.dt, self.substeps)
                             if self.mode == 'lockstep' and not v['source_sync'] else None)
        self._next_power: float | None = None   # sample k's power, measured with the step to k
        self.source_dir: np.ndarray | None = None
        self.dir_stamp: tuple[int, int] | None = None
        self.dir_count = 0
        self.beacon_db = 0.0                                 # dB offset of the beacon (-inf: dropout)
        self.level_count = 0
        self.source_sync = bool(v['source_sync'])
        self.source_timeouts = 0
        self.commands = 0
        self.bad_commands = 0
        self.timeouts = 0
        self.schedule_resets = 0      # realtime: times simulated time fell behind the wall clock
        self._diag_last: tuple[float, int, int] | None = None     # (wall, k, bad_commands) at the last status
        self.state = 'starting'
        self.wall_start: float | None = None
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
        self._trace = StepTrace(v['step_trace']) if v['step_trace'] else None
        self.clock_pub = self.create_publisher(Clock, '/clock', LOCKSTEP_QOS) if v['publish_clock'] else None
        self.cmd_sub = self.create_subscription(Float64MultiArray, '/effort_controller/commands',
                                                self.on_command, LOCKSTEP_QOS, raw=True)
        self.dir_sub = self.create_subscription(Vector3Stamped, '/signal_source/direction', self.on_direction,
                                                LATCHED_QOS)
        self.level_sub = self.create_subscription(Float64, '/signal_source/level', self.on_level, LATCHED_QOS)
        self.guard = self.create_guard_condition(lambda: None)
        stopper.attach(self.guard)
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
        self._source_ws = _rclpy.WaitSet(2, 1, 0, 0, 0, 0, self.context.handle) if self.source_sync else None
        self.clock_msg = Clock()
        self.js_wire = JointStateWire(list(v['joints']))    # published as CDR bytes (nodes.wire)
        self.diag = Diagnostics(self, self._status)
        self.get_logger().info(
            f'{self.plant.model} plant, {self.mode}'
            f'{f" x{self.rtf:g}" if self.mode == "realtime" else ""}: {self.cmd_sub.topic_name} + '
            f'{self.dir_sub.topic_name} -> {self.js_pub.topic_name}, {self.power_pub.topic_name}'
            f'{", " + self.clock_pub.topic_name if self.clock_pub else ""} at {self.rate_hz:g} Hz '
            f'(RK4 {v["physics_rate_hz"]:g} Hz); power model {self.power.model}, noise_std '
            f'{self.power.noise_std:g}, seed {v["seed"]}; θ0 = ({theta0[0, 0]:.4f}, {theta0[0, 1]:.4f}) rad'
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
        if 'power.noise_std' in changes:        # (the fast path checks plain_power on every sample)
            self.power = replace(self.power, noise_std=float(changes['power.noise_std']))
            self.meter.params = self.power
        if 'paused' in changes and not changes['paused'] and self.mode == 'realtime':
            self._resync()

    # -- inputs ---------------------------------------------------------------
    def on_command(self, raw: bytes) -> None:
        if self._trace is not None:
            self._trace.mark(TAKEN, self.k)
        self.commands += 1
        data = read_pair(raw)          # the CDR of [τ1, τ2]; any other layout through rclpy
        if data is None:
            data = deserialize_message(raw, Float64MultiArray).data
        if len(data) != 2 or not (math.isfinite(data[0]) and math.isfinite(data[1])):
            self.bad_commands += 1
            self.get_logger().warning(
                f'{self.cmd_sub.topic_name}: {list(data)!r} is not two finite torques [τ1, τ2]; rejected, '
                f'holding the last valid torque {self.tau[:, 0].tolist()!r} ({self.bad_commands} rejected so far)',
                throttle_duration_sec=5.0)
            return
        self.tau[0, 0] = data[0]
        self.tau[1, 0] = data[1]

    def _command_and_step(self, raw: bytes) -> bool:
        """on_command, integrate and the next sample's power in one compiled call (core.fastpath) for
        the plain case: a command of two torques whose sum is finite, the paper power model without
        noise or beacon offset; False, with nothing done, otherwise (then on_command takes it)."""
        if self._trace is not None:
            self._trace.mark(TAKEN, self.k)
        if self.source_dir is None or not plain_power(self.power, self.beacon_db):
            return False
        data = read_pair(raw)
        if data is None or not math.isfinite(data[0] + data[1]):
            return False
        self.commands += 1
        p = self.plain_sample(self.traj, data[0], data[1])
        self.k += 1
        if p != p:                             # NaN: the state is no longer finite
            self._diverged()
        self._next_power = p
        return True

    def on_direction(self, msg: Vector3Stamped) -> None:
        d = np.array([msg.vector.x, msg.vector.y, msg.vector.z])
        norm = float(np.linalg.norm(d))
        if not (np.all(np.isfinite(d)) and norm > 1e-12):
            self.get_logger().warning(f'{self.dir_sub.topic_name}: {d.tolist()!r} is not a direction; '
                                      f'keeping the last one', throttle_duration_sec=5.0)
            return
        if abs(norm - 1.0) > 1e-6:
            self.get_logger().warning(f'{self.dir_sub.topic_name}: |direction| = {norm:.6g}, not a unit '
                                      f'vector; normalised', throttle_duration_sec=5.0)
            d = d / norm
        first = self.source_dir is None
        self.source_dir = d
        self.meter.set_source(d)
        if self.plain_sample is not None:
            self.plain_sample.set_source(d)
        self.dir_stamp = (msg.header.stamp.sec, msg.header.stamp.nanosec)
        self.dir_count += 1
        if first:
            self.get_logger().info(f'source direction ({d[0]:.4f}, {d[1]:.4f}, {d[2]:.4f})')

    def on_level(self, msg: Float64) -> None:
        level = float(msg.data)
        if math.isnan(level) or level == math.inf:
            self.get_logger().warning(f'{self.level_sub.topic_name}: {level!r} is not a beacon level (dB); '
                                      f'keeping {self.beacon_db:g} dB', throttle_duration_sec=5.0)
            return
        self.level_count += 1
        db = -math.inf if level <= DROPOUT_DB else level
        if self.power.model == 'paper' and db != 0.0:
            self.get_logger().warning(f'{self.level_sub.topic_name}: beacon level {level:g} dB ignored: fading '
                                      f'and dropouts apply to the dB patterns (power.model gaussian or airy), '
                                      f'not paper', throttle_duration_sec=30.0)
            return
        self.beacon_db = db

    def _sync_source(self, executor: Any, stopper: Stopper) -> None:
        """source_sync: publish /clock t_k, wait for the source's direction (stamped t_k) and level."""
        stamp_from_seconds(self.clock_msg.clock, self.sim_time)
        want = (self.clock_msg.clock.sec, self.clock_msg.clock.nanosec)
        n_dir, n_level = self.dir_count, self.level_count
        start = time.monotonic()
        deadline = start + self.params['lockstep_timeout']
        resend = start + 0.1
        self.clock_pub.publish(self.clock_msg)
        while not stopper.stopped:
            if self.dir_count > n_dir and self.dir_stamp == want and self.level_count > n_level:
                return
            now = time.monotonic()
            if now > deadline:
                self.source_timeouts += 1
                self.get_logger().warning(
                    f'no source direction and level for t = {self.sim_time:.3f} s within '
                    f'{self.params["lockstep_timeout"]:g} s (lockstep_timeout; is signal_source running with '
                    f'publish_on_clock:=true?); using the latest ({self.source_timeouts} so far)',
                    throttle_duration_sec=2.0)
                return
            if now > resend:                       # a tick lost before the source's /clock reader matched
                self.clock_pub.publish(self.clock_msg)
                resend = now + 0.1
                service_executor(executor)
            self._take_source(0.02)

    def _take_source(self, timeout: float) -> None:
        """Wait (≤ ``timeout`` s) for and handle the source's level and direction messages, bypassing
        the executor (the source_sync hot path, like FastTake for the commands)."""
        ws = self._source_ws
        ws.clear_entities()
        ws.add_subscription(self.level_sub.handle)
        ws.add_subscription(self.dir_sub.handle)
        ws.add_guard_condition(self.guard.handle)
        ws.wait(int(timeout * 1e9))
        drain(self.level_sub, self.on_level)
        drain(self.dir_sub, self.on_direction)

    # -- one sample -----------------------------------------------------------
    def publish_sample(self) -> None:
        """Measure and publish sample k at t_k (power first: in lockstep the controller is waiting)."""
        self.publish_power()
        self.publish_state()

    def publish_power(self) -> None:
        """``/received_power`` of sample k (the lockstep critical path: the controller waits for it)."""
        p = self._next_power
        if p is not None:                      # measured with the step to sample k (_command_and_step)
            self._next_power = None
        elif self.source_dir is not None:
            th1, th2 = self.traj.positions()
            p = self.meter.measure(th1, th2, self.rng, self.beacon_db)
        if p is not None:
            payload = pack_float64(p)
            if self._trace is None:
                self._send_power(payload)
            else:
                self._trace.send(self._send_power, payload, self.k)

    def publish_state(self) -> None:
        """``/clock`` (every ``clock_every``-th sample) and ``/joint_states`` of sample k."""
        t = sample_time(self.k, self.rate_hz)
        th1, th2 = self.traj.positions()
        if self.clock_pub is not None and not self.source_sync and self.k % self.clock_every == 0:
            # (source_sync: sent before the wait, on every sample)
            stamp_from_seconds(self.clock_msg.clock, t)
            self.clock_pub.publish(self.clock_msg)
        sec, nanosec = split_seconds(t) if self.stamp_sim else self.get_clock().now().seconds_nanoseconds()
        tau = self.tau
        self._send_js(self.js_wire.pack(sec, nanosec, (th1, th2), self.traj.velocities(),
                                              (float(tau[0, 0]), float(tau[1, 0]))))

    def integrate(self) -> None:
        """One control period: ``substeps`` RK4 steps with the held torque; k += 1."""
        self.traj.step(self.dt, self.substeps)
        self.k += 1
        if not self.traj.finite():
            self._diverged()

    def _diverged(self) -> None:
        raise NodeError(f'the plant state diverged (non-finite) at t = {self.sim_time:.3f} s with torque '
                        f'{self.tau[:, 0].tolist()!r}; stopping')

    @property
    def sim_time(self) -> float:
        return sample_time(self.k, self.rate_hz)

    @property
    def done(self) -> bool:
        return self.n_total is not None and self.k >= self.n_total

    # -- main loops -----------------------------------------------------------
    def run(self, executor: Any, stopper: Stopper) -> None:
        if self.mode == 'lockstep':
            self._wait_ready(executor, stopper)
            self._run_lockstep(executor, stopper)
        else:
            self._run_realtime(executor, stopper)
        if self.done:
            self._finish()

    def _missing(self) -> list[str]:
        missing = []
        if self.source_dir is None:
            missing.append(f'the source direction on {self.dir_sub.topic_name}')
        if self.power_pub.get_subscription_count() == 0:
            missing.append(f'a subscriber of {self.power_pub.topic_name} (es_controller trigger:=sample)')
        if self.cmd_sub.get_publisher_count() == 0:
            missing.append(f'a publisher of {self.cmd_sub.topic_name}')
        missing += [f'{want} readers matched on {topic} (wait_subscribers; {have} so far)'
                    for topic, want, have in readers_short(zip((self.power_pub, self.js_pub),
                                                               self.params['wait_subscribers']))]
        if self.source_sync and self.clock_pub is not None:
            sources = {(i.node_namespace, i.node_name)
                       for i in self.get_publishers_info_by_topic(self.dir_sub.topic_name)}
            clocked = {(i.node_namespace, i.node_name)
                       for i in self.get_subscriptions_info_by_topic(self.clock_pub.topic_name)}
            if not sources & clocked:
                missing.append(f'the source subscribed to {self.clock_pub.topic_name} (source_sync: '
                               f'signal_source publish_on_clock:=true)')
        return missing

    def _wait_ready(self, executor: Any, stopper: Stopper) -> None:
        timeout = self.params['startup_timeout']
        deadline = time.monotonic() + timeout
        self.state = 'waiting for peers'
        while not stopper.stopped:
            missing = self._missing()
            if not missing:
                return
            if time.monotonic() > deadline:
                raise NodeError(f'lockstep cannot start: after {timeout:g} s (startup_timeout) still waiting '
                                f'for {"; ".join(missing)}')
            self.get_logger().info('lockstep waiting for ' + ', '.join(missing), throttle_duration_sec=5.0)
            executor.spin_once(timeout_sec=0.05)

    def _wait_matched(self, executor: Any, stopper: Stopper) -> None:
        """Before the first sample, until every subscriber the graph shows on /received_power and
        /joint_states is matched by this node's writer (at most ``startup_timeout`` s): the topics
        are volatile, so a reader matched late (a recorder) would miss the first samples.  The
        graph can list a reader a little before the writer has matched it."""
        deadline = time.monotonic() + self.params['startup_timeout']
        while not stopper.stopped and time.monotonic() < deadline:
            if all(pub.get_subscription_count() >= self.count_subscribers(pub.topic_name)
                   for pub in (self.power_pub, self.js_pub)):
                return
            executor.spin_once(timeout_sec=0.01)
        if not stopper.stopped:
            self.get_logger().warning('stepping although not every subscriber of the power and joint-state '
                                      'topics is matched yet: it may miss the first samples')

    def _hold_while_paused(self, executor: Any, stopper: Stopper) -> None:
        if not self.params['paused']:
            return
        self.state = 'paused'
        self.get_logger().info(f'paused at t = {self.sim_time:.3f} s (set paused:=false to go on)')
        paused_at = time.monotonic()
        while self.params['paused'] and not stopper.stopped:
            executor.spin_once(timeout_sec=0.05)
        if self.wall_start is not None:
            self.wall_start += time.monotonic() - paused_at
        self.state = 'running'

    def _run_lockstep(self, executor: Any, stopper: Stopper) -> None:
        fast = FastTake(self, self.cmd_sub, self.guard, self.params['busy_wait'])
        slow = WallRate(LOCKSTEP_SERVICE_PERIOD)
        self._hold_while_paused(executor, stopper)
        self._wait_matched(executor, stopper)
        self.state = 'running'
        self.wall_start = time.monotonic()
        self.get_logger().info('lockstep stepping')
        offset = self.commands                      # commands that came before stepping answer nothing
        # Per sample: power out, then what the controller does not wait for (joint states, /clock,
        # the executor's services and a pause) while it computes, then the wait, then the RK4
        # steps.  Between the command's arrival and the next power sample only on_command, the
        # integration and the measurement run (with source_sync also the source's round trip):
        # that is this process's share of the round trip.  A pause lands after sample k is out:
        # the controller's answer to it is taken when stepping resumes.
        while not stopper.stopped and not self.done:
            if self.source_sync:
                self._sync_source(executor, stopper)
            self.publish_power()
            self.publish_state()
            if slow.due():
                service_executor(executor)
                self._hold_while_paused(executor, stopper)
            wanted = offset + self.k + 1            # commands so far once τ_k has arrived
            deadline = None
            stepped = False                         # τ_k taken, stepped and measured in one call
            while self.commands < wanted and not stopper.stopped:
                msg = fast.take(0.02)
                if msg is not None:
                    if (self.plain_sample is not None and self.commands + 1 == wanted
                            and not stopper.stopped and self._command_and_step(msg)):
                        stepped = True
                        break
                    self.on_command(msg)
                    continue
                if deadline is None:                # first empty take: the wait began about 0.02 s ago
                    deadline = time.monotonic() + self.params['lockstep_timeout'] - 0.02
                if time.monotonic() > deadline:
                    self.timeouts += 1
                    self.get_logger().warning(
                        f'no command for sample {self.k} (t = {self.sim_time:.3f} s) within '
                        f'{self.params["lockstep_timeout"]:g} s (lockstep_timeout); holding the last torque '
                        f'({self.timeouts} timeouts so far)', throttle_duration_sec=2.0)
                    break
                service_executor(executor)
            if stopper.stopped:
                break
            if not stepped:
                self.integrate()

    def _resync(self) -> None:
        self._wall0 = time.monotonic()
        self._sim0 = self.sim_time

    def _run_realtime(self, executor: Any, stopper: Stopper) -> None:
        self._hold_while_paused(executor, stopper)
        self.state = 'running'
        self.wall_start = time.monotonic()
        self._resync()
        self.publish_sample()
        warned = False
        while not stopper.stopped and not self.done:
            if self.params['paused']:
                self._hold_while_paused(executor, stopper)
                self._resync()
                continue
            due = self._sim0 + self.rtf * (time.monotonic() - self._wall0)
            stepped = 0
            while sample_time(self.k + 1, self.rate_hz) <= due and stepped < CATCH_UP_MAX and not self.done:
                self.integrate()
                if not self.done:
                    self.publish_sample()
                stepped += 1
            if due - self.sim_time > LAG_RESET_PERIODS / self.rate_hz:
                if not warned:
                    self.get_logger().warning(f'cannot keep real_time_factor {self.rtf:g}: '
                                              f'{(due - self.sim_time) * 1e3:.1f} ms behind; simulated time '
                                              f'falls behind the wall clock (schedule reset, no burst stepping)')
                    warned = True
                self.schedule_resets += 1
                self._resync()
            wait = (sample_time(self.k + 1, self.rate_hz) - due) / self.rtf
            executor.spin_once(timeout_sec=min(max(wait, 0.0), 0.05))

    def on_exit(self) -> None:
        if self._trace is not None:                 # (a run stopped early keeps its marks too)
            self.get_logger().info(f'step trace: {self._trace.save()}')

    def _finish(self) -> None:
        wall = time.monotonic() - (self.wall_start or time.monotonic())
        t = self.sim_time
        self.state = 'finished'
        self.diag.publish()
        for pub in (self.power_pub, self.js_pub, self.clock_pub, self.diag.pub):
            if pub is not None:
                pub.wait_for_all_acked(Duration(seconds=2.0))
        self.get_logger().info(
            f'finished: {self.k} samples, {t:.3f} s simulated in {wall:.3f} s wall (real-time factor '
            f'{t / wall if wall > 0 else math.inf:.2f}), {self.commands} commands, {self.timeouts} timeouts')

    # -- diagnostics ----------------------------------------------------------
    def real_time_factor(self) -> float | None:
        if self.wall_start is None:
            return None
        wall = time.monotonic() - self.wall_start
        return self.sim_time / wall if wall > 0 else None

    def _status(self) -> tuple[int, str, dict[str, Any]]:
        rtf = self.real_time_factor()
        now = time.monotonic()
        last = self._diag_last
        if last is None and self.wall_start is not None:
            last = (self.wall_start, 0, 0)                   # first status: since stepping began
        self._diag_last = (now, self.k, self.bad_commands)
        rate = (self.k - last[1]) / (now - last[0]) if last is not None and now > last[0] else None
        rejected_now = self.bad_commands - last[2] if last is not None else self.bad_commands
        values = {'mode': self.mode, 'state': self.state, 'sim_time': f'{self.sim_time:.6f}',
                  'samples': self.k, 'commands_received': self.commands, 'commands_rejected': self.bad_commands,
                  'lockstep_timeouts': self.timeouts, 'schedule_resets': self.schedule_resets, 'source_timeouts': self.source_timeouts,
                  'achieved_rate_hz': f'{rate:.1f}' if rate is not None else 'n/a',
                  'duration': self.duration, 'beacon_db': f'{self.beacon_db:.3f}',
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
        if self.source_dir is None:
            return Diagnostics.WARN, 'no source direction yet: no power published', values
        return Diagnostics.OK, self.state, values


def main(args: list[str] | None = None) -> int:
    return run_node(PlantSimulator, args)


if __name__ == '__main__':
    sys.exit(main())
