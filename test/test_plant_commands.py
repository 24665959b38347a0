"""plant_simulator (real process): invalid torque commands are rejected, counted and never integrated.

The probe is the controller: it publishes one valid command while the plant is
paused (so it is in force from the first period on: in realtime a command acts
from its arrival), then commands of the wrong length and with NaN / ±inf
entries.  On the wire: every ``/joint_states`` effort after the first sample is
the valid command (the held torque), the trajectory equals the one integrated
with it alone, and ``/diagnostics`` counts the rejections with a WARN naming
them.
"""
from __future__ import annotations

import math

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Vector3, Vector3Stamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout
from test_nodes_common import DEEP, LATCHED, set_params

from antenna_es.core.plant import PlantParams, initial_state, rk4_step_cm

VALID = [0.05, -0.03]
INVALID = [[1.0], [1.0, 2.0, 3.0], [], [math.nan, 0.0], [0.0, math.inf], [-math.inf, 1.0]]
THETA0 = [0.5, 1.0]


def _plant_status(diags: list) -> list:
    return [st for msg in diags for st in msg.status if st.hardware_id.endswith('plant_simulator')]


def test_invalid_commands_rejected_counted_and_last_valid_torque_held(graph, probe):
    js = probe.collect(JointState, '/joint_states', DEEP)
    diags = probe.collect(DiagnosticArray, '/diagnostics', 50)
    plant = graph.add('plant_simulator', ['-p', 'mode:=realtime', '-p', f'initial_position:={THETA0}',
                                          '-p', 'publish_clock:=true', '-p', 'paused:=true'])
    graph.start()
    pub = probe.node.create_publisher(Float64MultiArray, '/effort_controller/commands', DEEP)
    src = probe.node.create_publisher(Vector3Stamped, '/signal_source/direction', LATCHED)
    src.publish(Vector3Stamped(vector=Vector3(x=0.0, y=0.0, z=1.0)))     # a source: the status can be OK
    def received(n: int):
        return lambda: any(dict((kv.key, kv.value) for kv in st.values).get('commands_received') == str(n)
                           for st in _plant_status(diags))
    probe.spin_until(lambda: pub.get_subscription_count() > 0, 20, 'plant up', [plant])
    pub.publish(Float64MultiArray(data=VALID))
    probe.spin_until(received(1), 10, 'the paused plant counting the valid command', [plant])
    set_params(probe, 'plant_simulator', {'paused': False})
    probe.spin_until(lambda: len(js) > 5 and list(js[-1].effort) == VALID, 10, 'the valid torque applied', [plant])
    for data in INVALID:
        pub.publish(Float64MultiArray(data=data))
    def counted(st) -> bool:
        return dict((kv.key, kv.value) for kv in st.values)['commands_rejected'] == str(len(INVALID))
    probe.spin_until(lambda: any(st.level == st.WARN and 'rejected' in st.message and counted(st)
                                 for st in _plant_status(diags)), 10, 'diagnostics counting the rejections', [plant])
    n = len(js)
    probe.spin_until(lambda: len(js) > n + 100, 10, 'more samples after the invalid commands', [plant])
    # every effort from the first period on is VALID: nothing invalid was ever applied
    efforts = np.array([m.effort for m in js])
    assert np.all(efforts[0] == 0.0)                  # sample 0: before any period
    np.testing.assert_array_equal(efforts[1:], np.broadcast_to(VALID, efforts[1:].shape))
    # and the state is the one integrated with VALID held since then (2 RK4 steps per 500 Hz sample)
    stamps = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in js])
    np.testing.assert_allclose(np.diff(stamps), 1 / 500, atol=1e-9)     # sim-time stamps, none missed
    prm = PlantParams()
    x = np.ascontiguousarray(initial_state(prm, np.array([js[0].position]), np.array([js[0].velocity])).T)
    tau = np.zeros((2, 1))
    pos = [x[0:2, 0].copy()]
    for k in range(1, len(js)):
        tau[:, 0] = efforts[k]                 # effort of sample k: the torque held over [t_k-1, t_k)
        x = rk4_step_cm(prm, x, tau, 1e-3, 2)
        pos.append(x[0:2, 0].copy())
    np.testing.assert_allclose(np.array([m.position for m in js]), np.array(pos), rtol=0, atol=1e-12)
    st = _plant_status(diags)[-1]
    values = {kv.key: kv.value for kv in st.values}
    for key in ('commands_received', 'commands_rejected', 'lockstep_timeouts', 'achieved_rate_hz'):
        assert key in values, values
    assert values['commands_received'] == str(1 + len(INVALID))
    assert values['lockstep_timeouts'] == '0'
    assert 0.0 < float(values['achieved_rate_hz']) < 600.0        # content, not a timing goal (loaded CI)
    assert 'not two finite torques' in plant.output()
    # a period without rejections is OK again
    k = len(diags)
    def again(st) -> bool:           # (or WARN only because a loaded machine made periods late: a true report)
        return st.level == DiagnosticStatus.OK or (st.level == DiagnosticStatus.WARN and 'periods late' in st.message)
    probe.spin_until(lambda: len(diags) > k + 1 and again(_plant_status(diags)[-1]), 10, 'OK again', [plant])
    assert {kv.key: kv.value for kv in _plant_status(diags)[-1].values}['commands_rejected'] == str(len(INVALID))
    assert plant.stop() == 0


def test_command_with_a_layout_is_applied(graph, probe):
    """The plant reads the usual [τ1, τ2] straight from its CDR (nodes.wire); a command that carries a
    MultiArrayLayout (as some publishers send) goes through rclpy's deserializer and is applied the same."""
    js = probe.collect(JointState, '/joint_states', DEEP)
    plant = graph.add('plant_simulator', ['-p', 'mode:=realtime', '-p', f'initial_position:={THETA0}'])
    graph.start()
    pub = probe.node.create_publisher(Float64MultiArray, '/effort_controller/commands', DEEP)
    probe.spin_until(lambda: pub.get_subscription_count() > 0 and len(js) > 5, 20, 'plant up', [plant])
    pub.publish(Float64MultiArray(data=VALID))
    probe.spin_until(lambda: list(js[-1].effort) == VALID, 10, 'the plain command applied', [plant])
    laid_out = [-0.02, 0.04]
    layout = MultiArrayLayout(dim=[MultiArrayDimension(label='joints', size=2, stride=2)], data_offset=0)
    pub.publish(Float64MultiArray(layout=layout, data=laid_out))
    probe.spin_until(lambda: list(js[-1].effort) == laid_out, 10, 'the command with a layout applied', [plant])
    assert 'not two finite torques' not in plant.output()
