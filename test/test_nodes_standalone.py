"""Each node alone (real process, isolated domain): comes up, publishes its topics, exits 0 on SIGINT/SIGTERM."""
from __future__ import annotations

import signal

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Vector3Stamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
from test_nodes_common import DEEP, LATCHED

from antenna_es.core.geometry import angles_to_direction

SIGNALS = [pytest.param(signal.SIGINT, id='SIGINT'), pytest.param(signal.SIGTERM, id='SIGTERM')]


@pytest.mark.parametrize('sig', SIGNALS)
def test_signal_source_alone(graph, probe, sig):
    dirs = probe.collect(Vector3Stamped, '/signal_source/direction', LATCHED)
    diags = probe.collect(DiagnosticArray, '/diagnostics')
    node = graph.add('signal_source', ['-p', 'theta:=[0.5, 1.0]', '-p', 'rate_hz:=20.0'])
    graph.start()
    probe.spin_until(lambda: len(dirs) >= 3 and diags, 20, 'directions and diagnostics', [node])
    v = dirs[-1].vector
    np.testing.assert_allclose([v.x, v.y, v.z], angles_to_direction(np.array([0.5, 1.0])), atol=1e-15)
    assert dirs[-1].header.frame_id == 'base'
    assert 'signal_source' in node.output() and '/signal_source/direction' in node.output()
    assert node.stop(sig) == 0


@pytest.mark.parametrize('sig', SIGNALS)
def test_plant_simulator_alone(graph, probe, sig):
    js = probe.collect(JointState, '/joint_states', DEEP)
    power = probe.collect(Float64, '/received_power', DEEP)
    clock = probe.collect(Clock, '/clock', DEEP)
    node = graph.add('plant_simulator', ['-p', 'mode:=realtime', '-p', 'publish_clock:=true',
                                         '-p', 'initial_position:=[1.0, 0.5]', '-p', 'joints:=[el, az]'])
    graph.start()
    probe.spin_until(lambda: len(js) >= 20 and len(clock) >= 20, 20, 'joint states and clock', [node])
    assert not power                                     # no source direction yet: no power
    assert js[0].name == ['el', 'az']
    np.testing.assert_allclose(js[0].position, [1.0, 0.5], atol=1e-12)
    assert len(js[0].velocity) == 2 and len(js[0].effort) == 2
    # a source appears: power follows; a command: the effort shows it and the plant moves
    dir_pub = probe.node.create_publisher(Vector3Stamped, '/signal_source/direction', LATCHED)
    d = Vector3Stamped()
    d.vector.x, d.vector.y, d.vector.z = angles_to_direction(np.array([np.pi / 4, np.pi / 2])).tolist()
    dir_pub.publish(d)
    probe.spin_until(lambda: len(power) >= 10, 20, 'received power', [node])
    expected = 1.0 - (0.5 * ((1.0 - np.pi / 4) ** 2 + (0.5 - np.pi / 2) ** 2) + 0.2)
    assert power[0].data == pytest.approx(expected, abs=1e-9)
    cmd_pub = probe.node.create_publisher(Float64MultiArray, '/effort_controller/commands', DEEP)
    probe.spin_until(lambda: cmd_pub.get_subscription_count() > 0, 10, 'plant subscribed to commands')
    cmd = Float64MultiArray(data=[0.5, -0.25])
    cmd_pub.publish(cmd)
    probe.spin_until(lambda: list(js[-1].effort) == [0.5, -0.25], 10, 'effort = command', [node])
    stamps = [m.clock.sec + m.clock.nanosec * 1e-9 for m in clock[-50:]]
    assert np.all(np.diff(stamps) > 0)
    assert node.stop(sig) == 0


@pytest.mark.parametrize('sig', SIGNALS)
def test_es_controller_alone(graph, probe, sig):
    cmds = probe.collect(Float64MultiArray, '/effort_controller/commands', DEEP)
    states = probe.collect(JointState, '/es_controller/state', DEEP)
    node = graph.add('es_controller', ['-p', 'rate_hz:=200.0', '-p', 'k1:=0.2', '-p', 'epsilon:=0.01',
                                       '-p', 'resume_ramp_s:=0.0'])
    graph.start()
    pub = probe.node.create_publisher(Float64, '/received_power', DEEP)
    probe.spin_until(lambda: pub.get_subscription_count() > 0, 20, 'controller subscribed', [node])
    probe.spin_until(lambda: len(cmds) >= 20, 20, 'commands before any sample', [node])
    assert all(list(m.data) == [0.0, 0.0] for m in cmds)   # nothing measured: zero torque at the fixed rate

    def fed() -> bool:                                   # a power stream, h = 0.3
        pub.publish(Float64(data=0.7))
        return len(cmds) >= 100
    probe.spin_until(fed, 20, 'timer commands', [node])
    taus = np.array([m.data for m in cmds])
    assert taus.shape[1] == 2 and np.all(np.isfinite(taus))
    bound = np.array([0.2, 0.1]) / 0.01 * 0.3
    assert np.all(np.abs(taus) <= bound + 1e-12) and np.abs(taus).max() > 0.5 * bound.max()
    assert states and states[-1].position[0] == pytest.approx(0.3)
    out = node.output()
    assert '/received_power' in out and '/effort_controller/commands' in out and 'timer' in out
    n = len(cmds)
    assert node.stop(sig) == 0
    probe.spin_until(lambda: len(cmds) > n and list(cmds[-1].data) == [0.0, 0.0], 10, 'final zero command')
    assert 'final zero command sent' in node.output()


@pytest.mark.parametrize('node_name, args, word', [
    ('es_controller', ['-p', 'epsilon:=-1.0'], 'epsilon'),
    ('es_controller', ['-p', 'dither:=triangle'], 'dither'),
    ('es_controller', ['-p', 'k1:=abc'], 'k1'),
    ('plant_simulator', ['-p', 'physics_rate_hz:=750.0'], 'physics_rate_hz'),
    ('plant_simulator', ['-p', 'inertia:=[1.0, 2.0]'], 'inertia'),
    ('plant_simulator', ['-p', 'mode:=fast'], 'mode'),
    ('signal_source', ['-p', 'theta:=[.nan, 1.0]'], 'theta'),
])
def test_bad_start_parameter_exits_2_with_reason(graph, node_name, args, word):
    node = graph.add(node_name, args)
    graph.start()
    node.proc.wait(30)
    assert node.proc.returncode == 2
    err = node.output()
    assert f"'{word}'" in err and 'error:' in err and 'Traceback' not in err


def test_integer_for_double_is_accepted(graph, probe):
    """k1:=1 (an integer) sets the double gain k1 = 1.0: each state's torque is (k1/ε) u1(φ) h."""
    states = probe.collect(JointState, '/es_controller/state', DEEP)
    node = graph.add('es_controller', ['-p', 'k1:=1', '-p', 'trigger:=sample'])
    graph.start()
    pub = probe.node.create_publisher(Float64, '/received_power', DEEP)
    probe.spin_until(lambda: pub.get_subscription_count() > 0, 20, 'controller subscribed', [node])

    def fed() -> bool:
        # a sample per spin until states arrive: the probe cannot see when the controller's state
        # writer has matched its reader, and an answer sent before that is lost
        pub.publish(Float64(data=0.5))
        return len(states) >= 3
    probe.spin_until(fed, 20, 'states', [node])
    for st in states:
        h, _phase = st.position
        assert h == pytest.approx(0.5)                               # h = p0 - p = 1 - 0.5
        assert st.effort[0] == pytest.approx(1.0 / 0.01 * st.velocity[0] * h, rel=1e-12)
    assert any(abs(st.effort[0]) > 1.0 for st in states)            # not all at a dither zero
    assert node.stop() == 0


def test_timer_controller_hears_a_best_effort_receiver(graph, probe):
    """A receiver driver publishing with rclpy's sensor-data QoS (best effort) reaches the timer controller."""
    from rclpy.qos import qos_profile_sensor_data
    cmds = probe.collect(Float64MultiArray, '/effort_controller/commands', DEEP)
    node = graph.add('es_controller', ['-p', 'rate_hz:=200.0', '-p', 'resume_ramp_s:=0.0'])
    graph.start()
    pub = probe.node.create_publisher(Float64, '/received_power', qos_profile_sensor_data)
    probe.spin_until(lambda: pub.get_subscription_count() > 0, 20, 'the controller matched the best-effort writer',
                     [node])

    def fed() -> bool:
        pub.publish(Float64(data=0.7))
        return any(any(v != 0.0 for v in m.data) for m in cmds)
    probe.spin_until(fed, 20, 'a law torque from the best-effort samples', [node])
    assert node.stop() == 0


def test_wrong_type_on_the_public_rclpy_api_exits_2_with_reason(graph, monkeypatch):
    """Without the private override table (ANTENNA_ES_PUBLIC_RCLPY=1) a wrong type is still one clear error."""
    monkeypatch.setenv('ANTENNA_ES_PUBLIC_RCLPY', '1')
    node = graph.add('es_controller', ['-p', 'k1:=abc'])
    graph.start()
    node.proc.wait(30)
    err = node.output()
    assert node.proc.returncode == 2, err
    assert "parameter 'k1'" in err and 'wrong type' in err and 'error:' in err and 'Traceback' not in err
