"""es_controller's pointing modes as a node (real processes): ~/mode, the mode services, the mode in
~/state and /diagnostics, the encoders it needs; and acquire_ku through ``antenna-es run`` (lockstep)."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger
from test_nodes_common import LATCHED
from test_pointing import starts
from test_safety_nodes import Rig

from antenna_es.bag.reader import BagReader
from antenna_es.core.geometry import angles_to_direction
from antenna_es.core.loop import simulate
from antenna_es.core.power import pointing_error
from antenna_es.core.scenario import load_scenario

BEAMWIDTH = 0.0254
MODES = {'modes.enabled': 'true', 'modes.beamwidth': BEAMWIDTH, 'modes.floor': -100.0, 'modes.start_mode': 'SEARCH',
         'power_units': 'dB', 'p0': -57.0, 'k1': 7.5e-4, 'k2': 1.125e-3}


def _call(rig: Rig, name: str) -> Trigger.Response:
    client = rig.probe.node.create_client(Trigger, f'/es_controller/{name}')
    rig.wait(client.service_is_ready, f'~/{name} service')
    future = client.call_async(Trigger.Request())
    rig.wait(future.done, f'~/{name} reply')
    return future.result()


def test_modes_on_the_wire_and_by_service(graph, probe):
    """No joint states: SEARCH cannot start (said in the log and /diagnostics), the floor's power is LOST;
    ~/program is refused with its reason, ~/hold and (with encoders) ~/search switch, each on ~/mode,
    in ~/state's frame_id and in the diagnostics."""
    modes = probe.collect(String, '/es_controller/mode', LATCHED)
    rig = Rig(graph, probe, MODES)
    rig.power = -100.0
    rig.wait(lambda: modes and modes[-1].data == 'LOST', 'mode LOST on ~/mode')
    d, v = rig.diag(lambda v: v.get('mode') == 'LOST', 'mode LOST in diagnostics')
    assert 'SEARCH needs /joint_states' in d.message and float(v['mode_since_s']) >= 0.0
    rig.wait(lambda: 'needs the encoders' in rig.node.output(), 'the log says why')
    res = _call(rig, 'program')
    assert not res.success and 'PROGRAM needs an ephemeris' in res.message
    assert _call(rig, 'hold').success
    rig.wait(lambda: modes[-1].data == 'HOLD', 'mode HOLD on ~/mode')
    rig.wait(lambda: rig.states[-1].header.frame_id == 'HOLD', '~/state frame_id HOLD')
    res = _call(rig, 'search')
    assert not res.success and 'no joint state' in res.message
    js = JointState(name=['tilt', 'azimuth'], position=[1.06, 2.8], velocity=[0.0, 0.0])
    rig.joint_state = js
    rig.wait(lambda: 'joint states arrive' in rig.node.output(), 'the encoders noticed')
    assert _call(rig, 'search').success
    rig.wait(lambda: modes[-1].data == 'SEARCH', 'mode SEARCH on ~/mode')
    assert [m.data for m in modes] == ['LOST', 'HOLD', 'SEARCH']
    assert rig.node.stop() == 0


def test_modes_need_a_beamwidth(graph):
    node = graph.add('es_controller', ['-p', 'modes.enabled:=true'])
    graph.start()
    node.proc.wait(30)
    assert node.proc.returncode == 2
    assert "'modes.beamwidth' is required" in node.output() and 'Traceback' not in node.output()


def test_the_modes_services_say_when_the_modes_are_off(graph, probe):
    rig = Rig(graph, probe)
    res = _call(rig, 'peak')
    assert not res.success and 'modes.enabled false' in res.message
    assert rig.node.stop() == 0


def test_acquire_ku_in_sil_from_five_beamwidths(tmp_path):
    """antenna-es run (lockstep, recorded) from 5 θ3dB off: ~/mode says SEARCH then PEAKING, the error
    ends below θ3dB/10, and the recorded trajectory is core.loop.simulate's (the encoders of each sample)."""
    scn = load_scenario('acquire_ku')
    theta0 = starts(scn, (5.0,), 8)[1]
    duration = 30.0
    out = tmp_path / 'bag'
    cmd = [sys.executable, '-m', 'antenna_es.cli', 'run', '--scenario', 'acquire_ku', '--theta0',
           *(repr(float(v)) for v in theta0), '--duration', str(duration), '--out', str(out)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=1800)     # (a hang guard only)
    assert proc.returncode == 0, (proc.stdout + proc.stderr)[-4000:]
    with BagReader(out) as bag:
        js = bag.read_many(['/joint_states'])['/joint_states']
        modes = [deserialize_message(m.data, String).data for m in bag.messages(['/es_controller/mode'])]
    assert modes == ['SEARCH', 'PEAKING']
    ref = simulate(scn, theta0, duration=duration)
    assert [e[1] for e in ref.mode_events[0]] == modes
    np.testing.assert_allclose(js['position'], ref.theta[:, 0], rtol=0, atol=1e-9)
    alpha = pointing_error(js['position'], angles_to_direction(np.array(scn.source.theta))) / scn.power.beamwidth
    assert alpha[0] == pytest.approx(5.0, rel=1e-3)
    assert np.mean(alpha[js['stamp'] >= duration - 5.0]) < 0.1          # on the beacon (θ3dB/10) after the hand-over
