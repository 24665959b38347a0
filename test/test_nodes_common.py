"""Helpers shared by the node tests (QoS, parameter-service calls); holds no tests itself."""
from __future__ import annotations

import math

import pytest
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

#: Lossless reception of a few seconds of 500 Hz topics in the probe.
DEEP = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=20000, reliability=ReliabilityPolicy.RELIABLE,
                  durability=DurabilityPolicy.VOLATILE)
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


def set_params(probe, node_name: str, params: dict, timeout: float = 10.0):
    """Set parameters through the node's services; returns the SetParametersResult list."""
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    client = AsyncParameterClient(probe.node, node_name)
    probe.spin_until(lambda: client.services_are_ready(), timeout, f'{node_name} parameter services')
    future = client.set_parameters([Parameter(k, value=v) for k, v in params.items()])
    probe.spin_until(future.done, timeout, f'{node_name} set_parameters reply')
    return future.result().results


def get_params(probe, node_name: str, names: list[str], timeout: float = 10.0) -> dict:
    from rclpy.parameter import parameter_value_to_python
    from rclpy.parameter_client import AsyncParameterClient
    client = AsyncParameterClient(probe.node, node_name)
    probe.spin_until(lambda: client.services_are_ready(), timeout, f'{node_name} parameter services')
    future = client.get_parameters(names)
    probe.spin_until(future.done, timeout, f'{node_name} get_parameters reply')
    return {n: parameter_value_to_python(v) for n, v in zip(names, future.result().values)}


def finite(x) -> bool:
    return all(math.isfinite(v) for v in x)


def test_fast_take_polls_within_its_timeout_and_takes_what_comes(probe):
    """busy_wait is the polling part of the timeout, not added to it: the paced controller loop
    polls with busy_wait one period long and a wait that ends at the next tick."""
    import time

    from std_msgs.msg import Float64

    from antenna_es.nodes.rclpy_private import ENABLED, FastTake
    if not ENABLED:
        pytest.skip('the private rclpy fast path is off on this rclpy')
    sub = probe.node.create_subscription(Float64, '/fast_take_test', lambda m: None, 10)
    fast = FastTake(probe.node, sub, probe.node.create_guard_condition(lambda: None), None, busy_wait=1.0)
    t0 = time.monotonic()
    assert fast.take(0.05) is None
    assert time.monotonic() - t0 < 0.5                  # polling stopped at the timeout, not after 1 s
    pub = probe.node.create_publisher(Float64, '/fast_take_test', 10)
    probe.spin_until(lambda: pub.get_subscription_count() > 0, 10.0, 'the subscription to match')
    pub.publish(Float64(data=2.5))
    got = None
    deadline = time.monotonic() + 5.0
    while got is None and time.monotonic() < deadline:
        got = fast.take(0.2)
    assert got is not None and got.data == 2.5


def test_service_executor_runs_what_is_ready_up_to_its_rounds_and_stops_when_idle(probe):
    from rclpy.executors import SingleThreadedExecutor

    from antenna_es.nodes.rclpy_private import service_executor
    calls = []
    guards = [probe.node.create_guard_condition(lambda i=i: calls.append(i)) for i in range(6)]
    ex = SingleThreadedExecutor(context=probe.context)
    ex.add_node(probe.node)
    try:
        service_executor(ex)                                # idle: returns, nothing run
        assert calls == []
        for g in guards[:3]:
            g.trigger()
        service_executor(ex)                                # three ready, four rounds: all three
        assert sorted(calls) == [0, 1, 2]
        calls.clear()
        for g in guards:
            g.trigger()
        service_executor(ex, rounds=4)                      # six ready: four now, the rest next time
        assert len(calls) == 4
        service_executor(ex)
        assert sorted(calls) == list(range(6))
    finally:
        ex.remove_node(probe.node)
        ex.shutdown()


def test_sil_parameters_poll_where_the_pair_has_cpus():
    from antenna_es.core.scenario import load_scenario
    from antenna_es.sil import LOCKSTEP_BUSY_WAIT, REALTIME_BUSY_WAIT, node_parameters
    scn = load_scenario('paper')
    lock = node_parameters(scn, [1.0, 1.0], 'lockstep', 10.0)
    real = node_parameters(scn, [1.0, 1.0], 'realtime', 10.0)
    assert lock['plant_simulator']['busy_wait'] == lock['es_controller']['busy_wait'] == LOCKSTEP_BUSY_WAIT
    assert real['es_controller']['busy_wait'] == REALTIME_BUSY_WAIT and real['plant_simulator']['busy_wait'] == 0.0


def test_controller_diagnostics_take_the_latest_window():
    """The controller's 1 Hz statistics read the newest entries only, oldest first."""
    from collections import deque

    from antenna_es.core.timing import recent
    d = deque([1.0, 2.0, 3.0, 4.0], maxlen=4)
    d.append(5.0)
    assert recent(d, 2).tolist() == [4.0, 5.0]
    assert recent(d, None).tolist() == recent(d, 10).tolist() == [2.0, 3.0, 4.0, 5.0]


def test_private_rclpy_use_is_confined_to_one_module():
    """Only nodes/rclpy_private.py reaches into rclpy internals (handles, wait sets, private members)."""
    import re
    from pathlib import Path
    nodes = Path(__file__).resolve().parents[1] / 'antenna_es' / 'nodes'
    private = re.compile(r'\.handle\b|_rclpy\b|implementation_singleton|_parameter_overrides|_apply_descriptor'
                         r'|take_message|publish_raw')
    offenders = [f'{path.name}:{i}' for path in sorted(nodes.glob('*.py')) if path.name != 'rclpy_private.py'
                 for i, line in enumerate(path.read_text().splitlines(), 1) if private.search(line)]
    assert not offenders, offenders


def test_public_rclpy_fallback_is_taken_when_asked():
    """ANTENNA_ES_PUBLIC_RCLPY=1 (or another rclpy version) turns the private fast paths off."""
    import subprocess
    import sys
    code = 'from antenna_es.nodes import rclpy_private as r; print(r.ENABLED, r.VERSION in r.TESTED)'
    on = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, check=True).stdout.split()
    off = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, check=True,
                         env={**__import__('os').environ, 'ANTENNA_ES_PUBLIC_RCLPY': '1'}).stdout.split()
    assert on == [on[1], on[1]] and off[0] == 'False'
