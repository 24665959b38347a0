"""es_controller safety (issue 5), one test per item, against a running node process.

The probe is the power source (a timer publishing ``/received_power``), the
joint-state source where limits are tested, and the command subscriber; every
assertion is about what appears on ``/effort_controller/commands`` (with
``~/state`` stamps, the controller's system-clock time of each command),
``/diagnostics`` and the node's log.  Waits are bounded conditions.
"""
from __future__ import annotations

import math
import signal
import threading
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import SetBool
from test_nodes_common import DEEP

RATE = 200.0                       # controller rate in these tests, Hz (light on a shared machine)
PERIOD = 1.0 / RATE
DELIVERY = 0.1                     # s: where a bound starts at the probe's send time, not the node's receipt
BOUND = np.array([0.2, 0.1]) / 0.01 * 0.3     # |τ| bound of the law for h = 0.3 (default gains)


class Rig:
    """One es_controller process and the probe's streams around it."""

    def __init__(self, graph, probe, params: dict | None = None, extra: list[str] | None = None,
                 name: str = 'es_controller', power_topic: str = '/received_power') -> None:
        self.probe = probe
        self.cmds = probe.collect(Float64MultiArray, '/effort_controller/commands', DEEP)
        self.states = probe.collect(JointState, f'/{name}/state', DEEP)
        self.diags: list = []
        probe.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 50)
        args = ['-p', f'rate_hz:={RATE}']
        for k, v in (params or {}).items():
            args += ['-p', f'{k}:={v}']
        self.node = graph.add('es_controller', args + list(extra or []))
        graph.start()
        self.power_pub = probe.node.create_publisher(Float64, power_topic, DEEP)
        self.js_pub = probe.node.create_publisher(JointState, '/joint_states', DEEP)
        self.power: float | None = None          # what the probe's timer publishes (None: nothing)
        self.sent: list[tuple[float, float]] = []   # (time.time(), value) of every published sample
        self.joint_state: JointState | None = None
        self.ticks = 0
        # the feed runs on its own thread, paced by the wall clock: a probe timer fires only while the test
        # thread spins, and a pause between waits longer than power_timeout would trip the watchdog
        self._pump = threading.Thread(target=self._run_pump, daemon=True)
        self._pump.start()
        self.wait(lambda: self.power_pub.get_subscription_count() > 0, 'controller subscribed to power')

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            if st.hardware_id.endswith('es_controller'):
                self.diags.append(st)

    def _run_pump(self) -> None:
        nxt = time.monotonic()
        while True:
            try:
                self._tick()
            except Exception:                    # the probe node is gone: the test is over
                return
            nxt = max(nxt + 0.005, time.monotonic())          # late: no burst to catch up
            time.sleep(max(0.0, nxt - time.monotonic()))

    def _tick(self) -> None:
        self.ticks += 1
        power, joint_state = self.power, self.joint_state    # set from the test thread at any time
        if power is not None:
            self.power_pub.publish(Float64(data=power))
            self.sent.append((time.time(), power))
        if joint_state is not None:
            self.js_pub.publish(joint_state)

    def wait(self, condition, what: str, timeout: float = 20.0) -> None:
        self.probe.spin_until(condition, timeout, what, [self.node])

    def wait_commands(self, n: int, what: str = 'commands') -> None:
        start = len(self.cmds)
        self.wait(lambda: len(self.cmds) >= start + n and len(self.states) >= start + n, f'{n} more {what}')

    def wait_count_after(self, since: int, t_after: float, count: int, what: str) -> None:
        """Until ``count`` states since index ``since`` are stamped after ``t_after`` (the node's clock)."""
        self.wait(lambda: np.count_nonzero(self.stamped(since)[0] > t_after) >= count, what)

    def taus(self, since: int = 0) -> np.ndarray:
        return np.array([m.data for m in self.cmds[since:]]).reshape(-1, 2)

    def stamped(self, since: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """(t, τ) from ~/state: the node's clock time of each command and the command."""
        st = self.states[since:]
        t = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in st])
        return t, np.array([m.effort for m in st]).reshape(-1, 2)

    def diag(self, condition=lambda d: True, what: str = 'a diagnostic') -> tuple[DiagnosticStatus, dict]:
        start = len(self.diags)
        self.wait(lambda: any(condition(_values(d)) for d in self.diags[start:]), what, timeout=10.0)
        d = next(d for d in self.diags[start:] if condition(_values(d)))
        return d, _values(d)

    def call_enable(self, value: bool) -> SetBool.Response:
        client = getattr(self, '_client', None) or self.probe.node.create_client(SetBool, '/es_controller/enable')
        self._client = client
        self.wait(client.service_is_ready, '~/enable service')
        future = client.call_async(SetBool.Request(data=value))
        self.wait(future.done, '~/enable reply')
        return future.result()


def _values(d: DiagnosticStatus) -> dict:
    return {kv.key: kv.value for kv in d.values}


def _running(d: DiagnosticStatus) -> bool:
    """OK, or WARN only because a loaded machine put the achieved rate > 1 % off or made ticks late
    (true reports)."""
    return d.level == DiagnosticStatus.OK or (
        d.level == DiagnosticStatus.WARN and all(part.startswith('achieved rate') or ' ticks late (> ' in part
                                                 for part in d.message.split('; ')))


def test_saturation_visible_in_commands(graph, probe):
    rig = Rig(graph, probe, {'max_torque': '[0.5, 0.25]', 'resume_ramp_s': 0.0})
    rig.power = 0.7                                      # h = 0.3: the law asks for up to 6 and 3 N·m
    rig.wait_commands(60)
    tau = rig.taus()
    assert np.all(np.abs(tau) <= [0.5, 0.25])
    assert np.isclose(np.abs(tau[:, 0]).max(), 0.5) and np.isclose(np.abs(tau[:, 1]).max(), 0.25)
    _, v = rig.diag(lambda v: v.get('saturating') == 'True', 'saturating in diagnostics')
    assert int(v['saturated_count']) > 0
    assert rig.node.stop() == 0


def test_rate_limit_visible_in_commands(graph, probe):
    rate = [5.0, 2.0]                                    # N·m/s: far below the law's slew
    rig = Rig(graph, probe, {'max_torque_rate': f'[{rate[0]}, {rate[1]}]', 'resume_ramp_s': 0.0})
    rig.power = 0.7
    rig.wait_commands(100)
    t, tau = rig.stamped()
    full = np.vstack([[0.0, 0.0], tau])                  # from rest: no jump at the start either
    dt = np.diff(np.concatenate([[t[0] - PERIOD], t]))
    slew = np.abs(np.diff(full, axis=0))
    assert np.all(slew[1:] <= np.asarray(rate) * dt[1:, None] + 1e-9)
    assert slew[0, 0] <= rate[0] * 2 * PERIOD + 1e-9     # first tick: at most a period or two from zero
    assert np.any(np.isclose(slew[1:, 0], rate[0] * dt[1:], rtol=1e-6))    # the limit is what binds
    assert np.abs(tau).max() < 0.5 * BOUND.max()
    _, v = rig.diag(lambda v: v.get('rate_limited') == 'True', 'rate_limited in diagnostics')
    assert int(v['rate_limited_count']) > 0
    assert rig.node.stop() == 0


def test_watchdog_zeroes_within_a_period_and_resume_ramps(graph, probe):
    timeout, ramp = 0.2, 0.5
    rig = Rig(graph, probe, {'power_timeout': timeout, 'resume_ramp_s': ramp})
    rig.power = 0.7
    rig.wait(lambda: rig.cmds and np.abs(rig.taus()).max() > 0.8 * BOUND.max(), 'law at full amplitude')
    rig.power = None                                     # the receiver goes silent
    k = rig.ticks
    rig.wait(lambda: rig.ticks > k + 1, 'the feed to go silent')   # a tick in flight may still have sent
    t_last = rig.sent[-1][0]
    n0 = len(rig.states)
    # the node's timeout runs from its receipt of the last sample, up to DELIVERY after t_last; the exact
    # one-period property of the filter is test_core_safety's
    fired = t_last + timeout
    bound = fired + PERIOD + DELIVERY
    rig.wait_count_after(n0, bound, int(0.5 * timeout * RATE), 'commands after the timeout')
    t, tau = rig.stamped(n0)
    assert np.all(tau[t > bound] == 0.0)                             # zero within a period of the timeout
    nonzero = t[np.any(tau != 0.0, axis=1)]
    assert nonzero.size and nonzero.max() <= bound
    d, v = rig.diag(lambda v: v.get('stale') == 'True', 'stale in diagnostics')
    assert d.level == DiagnosticStatus.ERROR and 'watchdog' in d.message and v['enabled'] == 'True'
    # samples return: the torque ramps up from zero over resume_ramp_s, no jump
    n1 = len(rig.states)
    rig.power = 0.7
    t_back = time.time()
    rig.wait_count_after(n1, t_back + ramp + DELIVERY, 20, 'commands over the ramp and after it')
    t, tau = rig.stamped(n1)
    assert np.all(np.abs(tau) <= BOUND * np.clip((t[:, None] - t_back) / ramp, 0.0, 1.0) + 1e-9)
    first = np.flatnonzero(np.any(tau != 0.0, axis=1))[0]
    assert np.abs(tau[first]).max() < 0.1 * BOUND.max()
    assert np.abs(tau[t > t_back + ramp + DELIVERY]).max() > 0.8 * BOUND.max()
    assert rig.node.stop() == 0
    out = rig.node.output()
    assert out.count('watchdog: no valid power sample') == 1 and 'power samples back' in out


def test_bad_samples_are_dropped_and_counted(graph, probe):
    rig = Rig(graph, probe)
    bad = [math.nan, math.inf, -math.inf, 2e6, -1.5e6]
    rig.power = math.nan                                 # only bad samples: nothing reaches the law
    rig.wait(lambda: len(rig.sent) >= 60, 'bad samples sent')
    rig.power = None
    _, v = rig.diag(lambda v: int(v.get('samples_received', 0)) >= 40, 'bad samples received')
    assert v['samples_dropped'] == v['samples_received']
    assert rig.cmds and np.all(rig.taus() == 0.0)        # nothing reached the law: zero torque at the fixed rate
    rig.power = 0.7                                      # a valid stream, with bad samples in between
    rig.wait_commands(20)
    _, v0 = rig.diag(lambda v: True)
    for p in bad * 10:
        rig.power_pub.publish(Float64(data=p))
        rig.probe.executor.spin_once(timeout_sec=0.002)
    rig.wait_commands(40)
    tau = rig.taus()
    assert np.all(np.isfinite(tau)) and np.all(np.abs(tau) <= BOUND + 1e-9) and np.abs(tau).max() > 0
    h = np.array([m.position[0] for m in rig.states])
    known = np.flatnonzero(~np.isnan(h))                 # NaN: the zero-torque ticks before any valid sample
    assert known.size and np.all(np.isnan(h[:known[0]])) and np.allclose(h[known[0]:], 0.3)  # h only from valid ones
    expected = int(v0['samples_dropped']) + len(bad) * 10
    _, v = rig.diag(lambda v: int(v.get('samples_dropped', 0)) == expected, f'{expected} drops counted')
    assert v['stale'] == 'False'
    assert rig.node.stop() == 0
    assert 'dropped power sample' in rig.node.output()


def test_enable_service_and_disabled_publishes_zero_at_rate(graph, probe):
    rig = Rig(graph, probe, {'start_enabled': 'false', 'resume_ramp_s': 0.2})
    rig.wait(lambda: len(rig.cmds) >= 20, 'zero commands while disabled (no power yet)')
    rig.power = 0.7
    n0, m0 = len(rig.cmds), len(rig.states)
    rig.wait(lambda: len(rig.cmds) >= n0 + 100 and len(rig.states) >= m0 + 100, 'zero commands while disabled')
    assert np.all(rig.taus() == 0.0)
    t, _ = rig.stamped(m0)
    assert np.median(np.diff(t)) < 1.5 * PERIOD          # published at the control rate (the node's stamps)
    d, v = rig.diag(lambda v: v.get('enabled') == 'False', 'disabled in diagnostics')
    assert d.level == DiagnosticStatus.WARN and 'disabled' in d.message
    res = rig.call_enable(True)
    assert res.success and 'enabled' in res.message
    rig.wait(lambda: np.abs(rig.taus(n0)).max() > 0.8 * BOUND.max(), 'the law after enable')
    d, v = rig.diag(lambda v: v.get('enabled') == 'True', 'enabled in diagnostics')
    assert _running(d), d.message
    res = rig.call_enable(False)
    t_off = time.time()
    assert res.success and 'disabled' in res.message
    n1 = len(rig.states)
    rig.wait_count_after(n1, t_off, 30, 'commands after disable')
    t, tau = rig.stamped(n1)
    assert np.all(tau[t > t_off] == 0.0)
    assert rig.call_enable(False).message == 'already disabled'
    assert rig.node.stop() == 0


@pytest.mark.parametrize('sig', [signal.SIGTERM, signal.SIGINT], ids=['SIGTERM', 'SIGINT'])
def test_signal_final_command_is_zero(graph, probe, sig):
    rig = Rig(graph, probe, {'resume_ramp_s': 0.0})
    rig.power = 0.7
    rig.wait(lambda: len(rig.cmds) > 10 and np.any(rig.taus()[-1] != 0.0), 'non-zero commands')
    assert rig.node.stop(sig) == 0
    n = len(rig.cmds)
    probe.spin_until(lambda: list(rig.cmds[-1].data) == [0.0, 0.0], 5, 'the final zero command')
    probe.spin_for(0.2)                                  # nothing may follow it
    assert list(rig.cmds[-1].data) == [0.0, 0.0] and len(rig.cmds) >= n
    assert np.any(rig.taus()[:-1] != 0.0)
    assert 'final zero command sent' in rig.node.output()


def test_soft_limits_zero_outward_torque_and_stale_joint_states_only_disable_the_check(graph, probe):
    rig = Rig(graph, probe, {'joints': '[el, az]', 'soft_limit_upper': '[0.5, .inf]',
                             'soft_limit_lower': '[-.inf, -1.0]', 'joint_state_timeout': 0.2,
                             'resume_ramp_s': 0.0})
    js = JointState()
    js.name = ['az', 'el']                               # matched by name, not by order
    js.position = [-1.2, 0.6]                            # el above its upper limit, az below its lower
    rig.joint_state = js
    rig.wait(lambda: rig.js_pub.get_subscription_count() > 0, 'controller subscribed to /joint_states')
    rig.power = 0.7
    rig.wait_commands(150)
    tau = rig.taus(20)
    assert np.all(tau[:, 0] <= 0.0) and tau[:, 0].min() < -0.5 * BOUND[0]   # el: only inward torque
    assert np.all(tau[:, 1] >= 0.0) and tau[:, 1].max() > 0.5 * BOUND[1]    # az: only inward torque
    _, v = rig.diag(lambda v: v.get('soft_limit_active') == 'True', 'soft limit in diagnostics')
    assert v['soft_limits_checked'] == 'True'
    # joint states stop: the check is off (diagnostic), the controller runs on
    rig.joint_state = None
    d, v = rig.diag(lambda v: v.get('soft_limits_checked') == 'False', 'limits unchecked in diagnostics')
    assert d.level == DiagnosticStatus.WARN and 'soft limits not checked' in d.message
    n = len(rig.cmds)
    rig.wait_commands(100)
    tau = rig.taus(n)
    assert tau[:, 0].max() > 0.5 * BOUND[0] and tau[:, 1].min() < -0.5 * BOUND[1]
    assert rig.node.stop() == 0
    assert rig.node.output().count('soft limits not checked') == 1


def test_h_nonpositive_zero_torque_warned_once_and_recovers(graph, probe):
    rig = Rig(graph, probe, {'p0': 1.0, 'resume_ramp_s': 0.0})
    rig.power = 1.2                                      # p0 below the measured power: h = -0.2
    rig.wait_commands(100)
    assert np.all(rig.taus() == 0.0)
    d, v = rig.diag(lambda v: v.get('h_invalid') == 'True', 'h invalid in diagnostics')
    assert d.level == DiagnosticStatus.WARN and 'h = p0 - p <= 0' in d.message and int(v['h_invalid_count']) > 0
    rig.power = 0.7
    rig.wait(lambda: np.abs(rig.taus()).max() > 0.8 * BOUND.max(), 'the law again with h > 0')
    d, v = rig.diag(lambda v: v.get('h_invalid') == 'False', 'h valid in diagnostics')
    assert _running(d), d.message
    assert rig.node.stop() == 0
    out = rig.node.output()
    assert out.count('the ES law needs h > 0') == 1 and '> 0 again: ES law resumed' in out


def test_diagnostics_content(graph, probe):
    rig = Rig(graph, probe, {'power_units': 'dB', 'p0': -20.0})
    rig.power = -40.0                                    # dBm; h = 20 dB
    rig.wait_commands(50)
    d, v = rig.diag(lambda v: v.get('achieved_rate_hz', 'n/a') != 'n/a' and v.get('ramp') == '1.000',
                    'a running status')
    assert d.name.endswith('es_controller') and _running(d), (d.level, d.message)
    for key in ('enabled', 'stale', 'saturating', 'achieved_rate_hz', 'period_jitter_p99_s', 'samples_dropped',
                'commands_published', 'h_invalid_count', 'latency_p50_s', 'latency_p99_s'):
        assert key in v, key
    assert v['enabled'] == 'True' and v['stale'] == 'False' and v['power_units'] == 'dB'
    assert 0.0 < float(v['achieved_rate_hz']) <= 1.5 * RATE       # content, not a timing goal (loaded CI)
    assert 0.0 <= float(v['period_jitter_p99_s']) < 0.5           # content, not a timing goal (loaded CI)
    assert int(v['commands_published']) > 0 and v['samples_dropped'] == '0' and v['h_invalid_count'] == '0'
    assert 0.0 <= float(v['latency_p50_s']) <= float(v['latency_p99_s']) < 1.0
    assert all(m.position[0] == pytest.approx(20.0) for m in rig.states)   # h = p0 − p in dB, unconverted
    assert rig.node.stop() == 0
