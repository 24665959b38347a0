"""Live parameter changes through the parameter services (AsyncParameterClient), on real processes.

The controller runs with ``trigger:=sample``: every power sample the probe sends
is answered with one command and one ``~/state`` (h, phase, u, τ), so each
torque can be checked against the law τ = (k/ε) u(φ) h.
"""
from __future__ import annotations

import math
import time

import numpy as np
import pytest
from geometry_msgs.msg import Vector3Stamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
from test_nodes_common import DEEP, LATCHED, get_params, set_params

from antenna_es.core.geometry import angles_to_direction

RATE = 500.0


class Loop:
    """Probe side of a sample-triggered controller: send p, get (τ, state)."""

    def __init__(self, graph, probe):
        self.probe = probe
        self.cmds = probe.collect(Float64MultiArray, '/effort_controller/commands', DEEP)
        self.states = probe.collect(JointState, '/es_controller/state', DEEP)
        self.node = graph.add('es_controller', ['-p', 'trigger:=sample', '-p', f'rate_hz:={RATE}'])
        graph.start()
        self.pub = probe.node.create_publisher(Float64, '/received_power', DEEP)
        probe.spin_until(lambda: self.pub.get_subscription_count() > 0 and
                         all(s.get_publisher_count() > 0 for s in probe.node.subscriptions
                             if s.topic_name in ('/effort_controller/commands', '/es_controller/state')),
                         20, 'controller connected', [self.node])
        # The probe sees its readers match, not when the controller's writers have matched them: an
        # answer sent before that is lost.  Samples one at a time until one is answered on both topics;
        # after that both writers reach the probe.
        for _ in range(20):
            if self._answered(0.5, 2.0):
                break
        else:
            pytest.fail('no sample answered on both /effort_controller/commands and /es_controller/state')

    def _answered(self, p: float, timeout: float) -> bool:
        nc, ns = len(self.cmds), len(self.states)
        self.pub.publish(Float64(data=p))
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if len(self.cmds) > nc and len(self.states) > ns:
                return True
            self.probe.executor.spin_once(timeout_sec=0.05)
        return False

    def sample(self, p: float) -> tuple[np.ndarray, JointState]:
        nc, ns = len(self.cmds), len(self.states)
        self.pub.publish(Float64(data=p))
        self.probe.spin_until(lambda: len(self.cmds) > nc and len(self.states) > ns, 10, 'answer', [self.node])
        tau, st = np.array(self.cmds[nc].data), self.states[ns]
        assert list(tau) == list(st.effort)                 # the command and the state of one sample
        return tau, st


def _gain(tau: np.ndarray, st: JointState, eps: float) -> np.ndarray:
    """k_i recovered from τ_i = (k_i/ε) u_i h."""
    h = st.position[0]
    return tau * eps / (np.array(st.velocity) * h)


def test_accepted_changes_change_the_torque_as_the_law_says(graph, probe):
    loop = Loop(graph, probe)
    for _ in range(3):
        tau, st = loop.sample(0.6)
    np.testing.assert_allclose(_gain(tau, st, 0.01), [0.2, 0.1], rtol=1e-9)
    assert st.position[0] == pytest.approx(0.4)                       # h = p0 − p
    # doubling k1 doubles |τ1| for the same h and dither value
    assert all(r.successful for r in set_params(probe, 'es_controller', {'k1': 0.4}))
    tau2, st2 = loop.sample(0.6)
    np.testing.assert_allclose(_gain(tau2, st2, 0.01), [0.4, 0.1], rtol=1e-9)
    # p0: h follows
    assert set_params(probe, 'es_controller', {'p0': 2.0})[0].successful
    tau3, st3 = loop.sample(0.6)
    assert st3.position[0] == pytest.approx(1.4)
    np.testing.assert_allclose(_gain(tau3, st3, 0.01), [0.4, 0.1], rtol=1e-9)
    # epsilon: phase continuous, then advancing at 1/ε_new per sample period
    phase_before = st3.position[1]
    assert set_params(probe, 'es_controller', {'epsilon': 0.02})[0].successful
    tau4, st4 = loop.sample(0.6)
    assert st4.position[1] - phase_before == pytest.approx((1.0 / RATE) / 0.02, rel=1e-9)
    np.testing.assert_allclose(_gain(tau4, st4, 0.02), [0.4, 0.1], rtol=1e-9)
    # dither: sincos2 → u = 2 (cos 2φ, sin 2φ)
    assert set_params(probe, 'es_controller', {'dither': 'sincos2'})[0].successful
    _, st5 = loop.sample(0.6)
    phi = st5.position[1]
    np.testing.assert_allclose(st5.velocity, [2 * math.cos(2 * phi), 2 * math.sin(2 * phi)], atol=1e-12)
    # an integer for a double (what `ros2 param set /es_controller k2 1` sends) is that double
    assert set_params(probe, 'es_controller', {'k2': 1})[0].successful
    assert get_params(probe, 'es_controller', ['k2'])['k2'] == 1.0
    assert loop.node.stop() == 0


def test_fade_time_fades_the_drive_out_below_p_min_and_back_in(graph, probe):
    loop = Loop(graph, probe)
    res = set_params(probe, 'es_controller', {'fade_time': 0.01})[0]
    assert not res.successful and 'needs p_min' in res.reason            # no gate: nothing to fade below
    assert set_params(probe, 'es_controller', {'p_min': 0.3})[0].successful
    assert set_params(probe, 'es_controller', {'fade_time': 0.01})[0].successful   # 5 sample periods
    powers = [0.6] * 2 + [0.1] * 7 + [0.6] * 7                                    # in, below the gate, in
    gains = []
    for p in powers:
        tau, st = loop.sample(p)
        ku = np.array([0.2, 0.1]) * np.array(st.velocity)
        gains.append(np.linalg.norm(tau) * 0.01 / (np.linalg.norm(ku) * 0.4))   # held h = 1.0 − 0.6
    want = [1.0, 1.0, 0.8, 0.6, 0.4, 0.2, 0.0, 0.0, 0.0, 0.2, 0.4, 0.6, 0.8, 1.0, 1.0, 1.0]
    np.testing.assert_allclose(gains, want, rtol=0, atol=1e-9)
    assert loop.node.stop() == 0


BAD = [
    ('epsilon', 0.0, 'epsilon'), ('epsilon', -0.01, 'epsilon'), ('epsilon', math.nan, 'epsilon'),
    ('epsilon', math.inf, 'epsilon'), ('k1', -0.2, 'k1'), ('k2', -1e-3, 'k2'), ('k1', math.nan, 'k1'),
    ('k2', math.inf, 'k2'), ('p0', math.nan, 'p0'), ('p0', -math.inf, 'p0'), ('k1', 'big', 'k1'),
    ('epsilon', True, 'epsilon'), ('dither', 'triangle', 'dither'), ('dither', 3.0, 'dither'),
    ('max_torque', [1.0], 'max_torque'), ('max_torque', [1.0, -1.0], 'max_torque'),
    ('rate_hz', 100.0, 'rate_hz'), ('trigger', 'timer', 'trigger'), ('fade_time', -1.0, 'fade_time'),
]


def test_invalid_values_are_rejected_and_change_nothing(graph, probe):
    loop = Loop(graph, probe)
    names = ['k1', 'k2', 'epsilon', 'p0', 'dither', 'max_torque', 'rate_hz', 'trigger']
    before = get_params(probe, 'es_controller', names)
    tau0, st0 = loop.sample(0.5)
    for name, value, word in BAD:
        res = set_params(probe, 'es_controller', {name: value})[0]
        assert not res.successful, (name, value)
        assert word in res.reason, (name, value, res.reason)
        if name not in ('rate_hz', 'trigger') and not isinstance(value, (str, bool)) or name == 'dither':
            assert any(w in res.reason for w in ('>', 'one of', 'numbers', 'range', 'finite')), res.reason
    assert get_params(probe, 'es_controller', names) == before
    tau1, st1 = loop.sample(0.5)
    np.testing.assert_allclose(_gain(tau1, st1, before['epsilon']), [before['k1'], before['k2']], rtol=1e-9)
    assert st1.position[1] - st0.position[1] == pytest.approx((1.0 / RATE) / before['epsilon'], rel=1e-9)
    assert loop.node.stop() == 0


def test_source_direction_and_plant_noise_live(graph, probe):
    dirs = probe.collect(Vector3Stamped, '/signal_source/direction', LATCHED)
    power = probe.collect(Float64, '/received_power', DEEP)
    sent: list = []                       # (the plant's send time, value): windows by the sender's clock
    probe.node.create_subscription(Float64, '/received_power',
                                   lambda m, i: sent.append((i['source_timestamp'] * 1e-9, m.data)), DEEP)
    src = graph.add('signal_source', ['-p', 'rate_hz:=20.0'])
    plant = graph.add('plant_simulator', ['-p', 'mode:=realtime', '-p', 'initial_position:=[0.7853981633974483, '
                                          '1.5707963267948966]', '-p', 'seed:=3'])
    graph.start()
    probe.spin_until(lambda: dirs and len(power) > 10, 20, 'direction and power', [src, plant])
    assert power[-1].data == pytest.approx(1.0 - 0.2, abs=1e-12)        # on target: h = offset
    assert set_params(probe, 'signal_source', {'theta': [0.5, 1.0]})[0].successful
    want = angles_to_direction(np.array([0.5, 1.0]))
    probe.spin_until(lambda: np.allclose([dirs[-1].vector.x, dirs[-1].vector.y, dirs[-1].vector.z], want),
                     10, 'new direction', [src])
    assert set_params(probe, 'signal_source', {'direction': [0.0, 0.0, 2.0]})[0].successful
    probe.spin_until(lambda: dirs[-1].vector.z == 1.0, 10, 'direction given as a vector (normalised)', [src])
    res = set_params(probe, 'signal_source', {'theta': [math.nan, 1.0]})[0]
    assert not res.successful and 'theta' in res.reason
    # noise on the plant's power, live; a negative level is refused
    res = set_params(probe, 'plant_simulator', {'power.noise_std': -0.1})[0]
    assert not res.successful and 'power.noise_std' in res.reason
    assert set_params(probe, 'plant_simulator', {'power.noise_std': 0.05})[0].successful
    t_set = time.time()                   # the plant applied it before answering
    probe.spin_until(lambda: sum(t > t_set for t, _ in sent[-400:]) >= 150, 20, 'noisy power', [plant])
    tail = np.array([v for t, v in sent if t > t_set][:150])
    assert 0.02 < np.std(np.diff(tail)) / math.sqrt(2) < 0.1
    res = set_params(probe, 'plant_simulator', {'inertia': [1.0, 1.0, 1.0]})[0]
    assert not res.successful and 'read-only' in res.reason
    assert src.stop() == 0 and plant.stop() == 0


def test_param_with_an_empty_default_list_takes_its_type_from_item():
    from rclpy.parameter import Parameter

    from antenna_es.nodes.params import Param
    topics = Param('topics', [], 'topics to record', item=str)
    assert topics.type == Parameter.Type.STRING_ARRAY and topics.is_array and not topics.is_number
    assert topics.descriptor().type == Parameter.Type.STRING_ARRAY.value
    assert topics.allowed() == 'a list of strings'
    assert topics.check([]) is None and topics.check(['/a', '/b']) is None
    assert topics.check([1, 2]) == "parameter 'topics' = [1, 2] is not allowed; it must be a list of strings"
    gains = Param('gains', [], 'gains', item=float, low=0.0)
    assert gains.type == Parameter.Type.DOUBLE_ARRAY and 'finite numbers >= 0' in gains.allowed()
    assert gains.check([1.0]) is None and gains.check([-1.0]) is not None
    assert Param('theta', [0.5, 1.0], 'angles').type == Parameter.Type.DOUBLE_ARRAY     # as before: first element
    with pytest.raises(TypeError, match="'topics'.*item="):
        Param('topics', [], 'no element type')


def test_param_set_declares_an_empty_default_list_and_takes_overrides(probe):
    from rclpy.parameter import Parameter

    from antenna_es.errors import ConfigError
    from antenna_es.nodes.params import Param, ParamNode, ParamSet
    from antenna_es.nodes.rclpy_private import ENABLED
    spec = Param('topics', [], 'topics', item=str)

    def declared(overrides):
        node = ParamNode('empty_list_test', context=probe.context, parameter_overrides=overrides)
        try:
            return ParamSet(node, [spec]).values['topics'], node.describe_parameter('topics').type
        finally:
            node.destroy_node()
    assert declared([]) == ([], Parameter.Type.STRING_ARRAY.value)
    assert declared([Parameter('topics', value=['/a', '/b'])]) == (['/a', '/b'], Parameter.Type.STRING_ARRAY.value)
    if ENABLED:                                  # the override's value is named only on the private path
        with pytest.raises(ConfigError) as exc:
            declared([Parameter('topics', value=[1, 2])])
        assert str(exc.value) == "parameter 'topics' = [1, 2] is not allowed; it must be a list of strings"
