"""Lockstep SIL (real processes): the recorded trajectory equals core.loop.simulate; runs are identical."""
from __future__ import annotations

import numpy as np
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from test_nodes_common import DEEP, set_params

from antenna_es.core.loop import simulate
from antenna_es.core.scenario import load_scenario

DURATION = 3.0


def _probe_streams(probe) -> tuple[list, list, list]:
    """The probe's /joint_states and command lists, and their two subscriptions.

    Kept for every run of a test: a reader created while a run's nodes start may be matched on the
    reader side (publisher count > 0) before the writer side has matched it, and a fast lockstep run
    can finish in that gap; readers that already exist are found by each writer as it starts.
    """
    js = probe.collect(JointState, '/joint_states', DEEP)
    cmds = probe.collect(Float64MultiArray, '/effort_controller/commands', DEEP)
    return js, cmds, list(probe.node.subscriptions)[-2:]


def _lockstep_run(graph, probe, streams, duration: float = DURATION, run: int = 1) -> tuple[list, list]:
    """One lockstep run of the three nodes (process names suffixed by ``run``); the probe records it.

    Returns the run's messages: those ``streams`` received after it started.
    """
    all_js, all_cmds, subs = streams
    j0, c0 = len(all_js), len(all_cmds)
    source = graph.add('signal_source', [], name=f'signal_source_{run}')
    controller = graph.add('es_controller', ['-p', 'trigger:=sample', '-p', 'wait_subscribers:=[2, 0]'],
                           name=f'es_controller_{run}')                      # commands: plant, probe
    plant = graph.add('plant_simulator', ['-p', 'mode:=lockstep', '-p', f'duration:={duration}',
                                          '-p', 'publish_clock:=true', '-p', 'paused:=true',
                                          '-p', 'wait_subscribers:=[1, 1]'],      # controller; the probe
                      name=f'plant_simulator_{run}')
    graph.start()
    procs = [source, controller, plant]
    probe.spin_until(lambda: all(s.get_publisher_count() > 0 for s in subs), 30, 'graph up', procs)
    results = set_params(probe, 'plant_simulator', {'paused': False})
    assert results[0].successful, results[0].reason
    n = int(round(duration * 500))
    probe.spin_until(lambda: plant.poll() is not None and len(all_js) - j0 >= n and len(all_cmds) - c0 >= n, 120,
                     lambda: f'{n} lockstep samples (got {len(all_js) - j0} joint states and {len(all_cmds) - c0} '
                             f'commands; plant exit code {plant.poll()}):\n{plant.output()[-2000:]}',
                     [source, controller])
    assert plant.returncode == 0, plant.output()[-3000:]
    assert 'finished:' in plant.output()
    assert controller.stop() == 0
    probe.spin_until(lambda: len(all_cmds) - c0 > n, 10, 'the final zero command')
    assert source.stop() == 0
    # the next run's "graph up" must not be this run's publishers still matched
    probe.spin_until(lambda: all(s.get_publisher_count() == 0 for s in subs), 20, 'this run\'s publishers gone')
    return all_js[j0:], all_cmds[c0:]


def test_lockstep_equals_headless_reference(graph, probe):
    js, cmds = _lockstep_run(graph, probe, _probe_streams(probe))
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


def test_lockstep_runs_are_identical(tmp_path):
    """Two lockstep runs of one config (each its own processes and ROS domain) record the same commands.

    Each run gets its own domain and is read from its bag: one probe across two graphs in one domain
    can miss the second run's messages although its readers report the writers matched.
    """
    from antenna_es.bag.reader import BagReader
    from antenna_es.sil import RunConfig, run_sil
    cmds = []
    for name in ('a', 'b'):
        res = run_sil(RunConfig(duration=2.0, out=tmp_path / name), progress=None)
        assert set(res.exit_codes.values()) == {0}, res.exit_codes
        with BagReader(tmp_path / name) as bag:
            cmds.append(bag.read_series('/effort_controller/commands')['data'])
    a, b = cmds
    assert len(a) >= 1000 and np.abs(a).max() > 0.1           # every sample answered, a real trajectory
    np.testing.assert_array_equal(a, b)


def test_lockstep_waits_for_the_readers_it_is_told_of(graph, probe):
    """wait_subscribers: the plant does not send sample 0 before that many readers are matched on
    /received_power and /joint_states (antenna-es run names its controller and recorder); then every
    reader gets every sample from t = 0.  The probe is the controller (it answers each power sample)."""
    from geometry_msgs.msg import Vector3Stamped
    from std_msgs.msg import Float64
    from test_nodes_common import LATCHED
    src = probe.node.create_publisher(Vector3Stamped, '/signal_source/direction', LATCHED)
    d = Vector3Stamped()
    d.vector.y = d.vector.z = 0.5 ** 0.5
    src.publish(d)
    cmd = probe.node.create_publisher(Float64MultiArray, '/effort_controller/commands', DEEP)
    first: list = []

    def answer(msg) -> None:
        first.append(msg)
        cmd.publish(Float64MultiArray(data=[0.01, -0.01]))
    probe.node.create_subscription(Float64, '/received_power', answer, DEEP)
    plant = graph.add('plant_simulator', ['-p', 'mode:=lockstep', '-p', 'duration:=0.2', '-p', 'startup_timeout:=60.0',
                                          '-p', 'wait_subscribers:=[2, 1]'])
    graph.start()
    probe.spin_until(lambda: '2 readers matched on /received_power (wait_subscribers; 1 so far)' in plant.output()
                     and '1 readers matched on /joint_states' in plant.output(), 30, 'the plant waiting', [plant])
    assert not first                                     # one power reader of two: no sample yet
    second = probe.collect(Float64, '/received_power', DEEP)
    js = probe.collect(JointState, '/joint_states', DEEP)
    probe.spin_until(lambda: plant.poll() is not None, 30, 'the plant to finish')
    assert plant.returncode == 0, plant.output()[-2000:]
    probe.spin_until(lambda: len(js) >= 100 and len(second) >= 100, 10, 'every sample')
    assert len(first) == len(second) == len(js) == 100
    assert js[0].header.stamp.sec == 0 and js[0].header.stamp.nanosec == 0     # from sample 0
    assert [m.data for m in first] == [m.data for m in second]


def test_controller_answers_only_once_its_readers_are_matched(graph, probe):
    """es_controller wait_subscribers (trigger sample): no /received_power subscription, so no lockstep
    sample, before that many readers are matched on the commands (a reader the writer has not matched
    yet misses the answers; docs/nodes.md, "Lockstep protocol"); then every reader gets the answer to
    every sample."""
    from std_msgs.msg import Float64
    power = probe.node.create_publisher(Float64, '/received_power', DEEP)
    first = probe.collect(Float64MultiArray, '/effort_controller/commands', DEEP)
    controller = graph.add('es_controller', ['-p', 'trigger:=sample', '-p', 'wait_subscribers:=[2, 0]'])
    graph.start()
    probe.spin_until(lambda: 'waiting for matched readers (wait_subscribers): 2 on /effort_controller/commands '
                             '(1 so far)' in controller.output(), 30, 'the controller waiting', [controller])
    assert power.get_subscription_count() == 0
    second = probe.collect(Float64MultiArray, '/effort_controller/commands', DEEP)
    probe.spin_until(lambda: power.get_subscription_count() > 0, 30, 'the power subscription', [controller])
    for k in range(20):
        power.publish(Float64(data=0.5 + 0.01 * k))
    probe.spin_until(lambda: len(first) >= 20 and len(second) >= 20, 30,
                     lambda: f'20 answers on both readers (got {len(first)}, {len(second)})', [controller])
    assert [list(m.data) for m in first] == [list(m.data) for m in second]
    assert any(abs(v) > 0 for m in first for v in m.data)        # the law's torques, not the idle zeros
