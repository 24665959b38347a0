"""Lockstep SIL (real processes): the recorded trajectory equals core.loop.simulate; runs are identical."""
from __future__ import annotations

import numpy as np
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from antenna_es.core.loop import simulate
from antenna_es.core.scenario import load_scenario

from test_nodes_common import DEEP, set_params

DURATION = 3.0


def _lockstep_run(graph, probe, duration: float = DURATION, run: int = 1) -> tuple[list, list]:
    """One lockstep run of the three nodes (process names suffixed by ``run``); the probe records it."""
    js = probe.collect(JointState, '/joint_states', DEEP)
    cmds = probe.collect(Float64MultiArray, '/effort_controller/commands', DEEP)
    source = graph.add('signal_source', [], name=f'signal_source_{run}')
    controller = graph.add('es_controller', ['-p', 'trigger:=sample'], name=f'es_controller_{run}')
    plant = graph.add('plant_simulator', ['-p', 'mode:=lockstep', '-p', f'duration:={duration}',
                                          '-p', 'publish_clock:=true', '-p', 'paused:=true'],
                      name=f'plant_simulator_{run}')
    graph.start()
    procs = [source, controller, plant]
    subs = list(probe.node.subscriptions)[-2:]
    probe.spin_until(lambda: all(s.get_publisher_count() > 0 for s in subs), 30, 'graph up', procs)
    results = set_params(probe, 'plant_simulator', {'paused': False})
    assert results[0].successful, results[0].reason
    n = int(round(duration * 500))
    probe.spin_until(lambda: plant.poll() is not None and len(js) >= n and len(cmds) >= n, 120,
                     f'{n} lockstep samples (got {len(js)}, {len(cmds)})', [source, controller])
    assert plant.returncode == 0, plant.output()[-3000:]
    assert 'finished:' in plant.output()
    assert controller.stop() == 0
    probe.spin_until(lambda: len(cmds) > n, 10, 'the final zero command')
    assert source.stop() == 0
    # the next run's "graph up" must not be this run's publishers still matched
    probe.spin_until(lambda: all(s.get_publisher_count() == 0 for s in subs), 20, 'this run\'s publishers gone')
    for sub in subs:
        probe.node.destroy_subscription(sub)
    return js, cmds


def test_lockstep_equals_headless_reference(graph, probe):
    js, cmds = _lockstep_run(graph, probe)
    scn = load_scenario('paper')
    ref = simulate(scn, duration=DURATION)
    n = ref.t.size
    assert len(js) == n
    stamps = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in js])
    np.testing.assert_allclose(stamps, ref.t, atol=1e-9)
    theta = np.array([m.position for m in js])
    assert js[0].name == ['tilt', 'azimuth']
    np.testing.assert_allclose(theta, ref.theta[:, 0, :], rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.array([m.velocity for m in js]), ref.theta_dot[:, 0, :], rtol=0, atol=1e-9)
    tau = np.array([m.data for m in cmds[:n]])
    np.testing.assert_allclose(tau, ref.tau[:, 0, :], rtol=0, atol=1e-12)
    # effort in /joint_states: the torque held over the period before the sample
    np.testing.assert_array_equal(np.array([m.effort for m in js[1:]]), tau[:-1])
    assert list(cmds[-1].data) == [0.0, 0.0]            # the controller's goodbye: zero torque


def test_lockstep_runs_are_identical(graph, probe):
    _, cmds1 = _lockstep_run(graph, probe, duration=2.0, run=1)
    _, cmds2 = _lockstep_run(graph, probe, duration=2.0, run=2)
    a = [tuple(m.data) for m in cmds1]
    b = [tuple(m.data) for m in cmds2]
    assert len(a) == len(b) == 1001
    assert a == b
