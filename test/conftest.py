"""Shared fixtures: an isolated ROS graph per test and a probe node inside it.

Every integration test gets its own ``ROS_DOMAIN_ID`` (locked, see
``antenna_es.launch.lease_domain``) with localhost-only discovery; waits are
bounded (``probe.spin_until``) and every process is stopped at teardown.
"""
from __future__ import annotations

import os
import sys
import time

import pytest

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.pop('ROS_LOCALHOST_ONLY', None)
# a domain id from the caller's shell would be taken as is (unlocked) by every `antenna-es run` a test
# starts, and parallel runs would share it: each test leases its own instead
os.environ.pop('ROS_DOMAIN_ID', None)
os.environ.setdefault('AMENT_PREFIX_PATH', sys.prefix)

from antenna_es.launch import Graph  # noqa: E402


def pytest_addoption(parser):
    parser.addoption('--run-slow', action='store_true', help='also run the tests marked slow')


def pytest_collection_modifyitems(config, items):
    if config.getoption('--run-slow'):
        return
    skip = pytest.mark.skip(reason='slow: run with --run-slow')
    for item in items:
        if 'slow' in item.keywords:
            item.add_marker(skip)


@pytest.fixture
def graph(tmp_path):
    """A :class:`antenna_es.launch.Graph` in a fresh domain; stopped at teardown."""
    with Graph(log_dir=tmp_path / 'logs') as g:
        yield g


def _what(what) -> str:
    return what() if callable(what) else what


class Probe:
    """An rclpy node in the test process, in the graph's domain."""

    def __init__(self, domain_id: int):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        self.rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node('test_probe', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def collect(self, msg_type, topic: str, qos=10) -> list:
        """Subscribe to ``topic``; returns the list messages are appended to."""
        received: list = []
        self.node.create_subscription(msg_type, topic, received.append, qos)
        return received

    def spin_until(self, condition, timeout: float, what='condition', processes=()) -> None:
        """Spin until ``condition()``; fail after ``timeout`` s or if a process died.

        ``what`` names the condition in the failure; a callable is asked at the failure (counts then).
        """
        deadline = time.monotonic() + timeout
        while not condition():
            for p in processes:
                if p.poll() is not None:
                    pytest.fail(f'{p.name} exited ({p.returncode}) while waiting for {_what(what)}:\n'
                                f'{p.output()[-3000:]}')
            if time.monotonic() > deadline:
                pytest.fail(f'timed out after {timeout} s waiting for {_what(what)}')
            self.executor.spin_once(timeout_sec=0.05)

    def spin_for(self, seconds: float) -> None:
        """Keep spinning for a fixed time (to collect a window of messages, not to wait)."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.02)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)


@pytest.fixture
def probe(graph):
    p = Probe(graph.domain_id)
    yield p
    p.close()
