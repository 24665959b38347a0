"""A graph's nodes do not outlive the process that started them (nodes.runtime.stop_with_graph)."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

STARTER = """
import sys, time
from antenna_es.launch import Graph
g = Graph(fork={fork})
node = g.add('signal_source', ['-p', 'rate_hz:=20.0'])
g.start()
print(node.proc.pid, flush=True)
time.sleep(600)
"""


def _gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    with open(f'/proc/{pid}/stat') as fh:                    # a zombie has exited too
        return fh.read().rsplit(')', 1)[1].split()[0] == 'Z'


@pytest.mark.parametrize('fork', [False, True])
def test_a_killed_starter_leaves_no_node_behind(fork):
    starter = subprocess.Popen([sys.executable, '-c', STARTER.format(fork=fork)], stdout=subprocess.PIPE,
                               text=True)
    try:
        pid = int(starter.stdout.readline())
        assert not _gone(pid)
        starter.kill()                                        # no chance to stop its nodes itself
        starter.wait(30)
        deadline = time.monotonic() + 60
        while not _gone(pid) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert _gone(pid), f'node {pid} still running after its starter was killed'
    finally:
        if starter.poll() is None:
            starter.kill()
        try:
            os.kill(pid, signal.SIGKILL)
        except (ProcessLookupError, UnboundLocalError, NameError):
            pass
