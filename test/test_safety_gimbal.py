"""config/gimbal_example.yaml loads, starts disabled (zero commands at rate) and enables through ~/enable."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml
from diagnostic_msgs.msg import DiagnosticStatus
from sensor_msgs.msg import JointState
from test_safety_nodes import Rig

CONFIG = Path(__file__).resolve().parents[1] / 'config' / 'gimbal_example.yaml'


def test_gimbal_example_starts_disabled_and_enables(graph, probe):
    prm = yaml.safe_load(CONFIG.read_text())['es_controller']['ros__parameters']
    assert prm['start_enabled'] is False and prm['trigger'] == 'timer' and prm['power_units'] == 'dB'
    rig = Rig(graph, probe, extra=['--params-file', str(CONFIG), '-r', '/received_power:=/beacon/power_dbm'],
              power_topic='/beacon/power_dbm')
    js = JointState()
    js.name = list(prm['joints'])
    js.position = [0.8, 0.0]                             # inside the soft limits
    rig.joint_state = js
    h = 3.0
    rig.power = prm['p0'] - h                            # dBm: the tuning's h* at the peak
    amplitude = min(prm['k1'], prm['k2']) * h / prm['epsilon']      # the law's torque amplitude, N m
    rig.wait(lambda: len(rig.cmds) >= 200, 'zero commands while disabled')
    assert np.all(rig.taus() == 0.0)
    d, v = rig.diag(lambda v: v.get('enabled') == 'False' and v.get('samples_received', '0') != '0',
                    'disabled, with samples, in diagnostics')
    assert d.level == DiagnosticStatus.WARN and 'disabled' in d.message
    assert v['rate_setpoint_hz'] == '500.0' and v['power_units'] == 'dB' and v['joints'] == ','.join(prm['joints'])
    n = len(rig.cmds)
    res = rig.call_enable(True)
    assert res.success and 'ramps up' in res.message
    rig.wait(lambda: np.abs(rig.taus(n)).max() > 0.5 * amplitude, 'torque after enable')
    tau = rig.taus(n)
    first = np.flatnonzero(np.any(tau != 0.0, axis=1))[0]
    limit = np.asarray(prm['max_torque'])
    assert np.all(np.abs(tau) <= limit) and np.abs(tau[first]).max() < 0.05 * amplitude   # ramped in, no jump
    assert all(m.name == list(prm['joints']) for m in rig.states[-5:])
    assert rig.node.stop() == 0
    out = rig.node.output()
    assert 'DISABLED' in out and '/beacon/power_dbm' in out and 'ignoring unknown parameter' not in out
    probe.spin_until(lambda: list(rig.cmds[-1].data) == [0.0, 0.0], 5, 'the final zero command')
