"""Graph(fork=True): node processes forked from the fork server behave as freshly started ones."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from std_msgs.msg import Float64

from antenna_es.forkserver import ForkedChild, subreaper_supported
from antenna_es.launch import Graph

pytestmark = pytest.mark.skipif(not subreaper_supported(), reason='needs Linux child subreapers')


def _ppid(pid: int) -> int:
    return int(Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[1])


def _environ(pid: int) -> dict[str, str]:
    items = Path(f'/proc/{pid}/environ').read_bytes().split(b'\0')
    return dict(item.decode().split('=', 1) for item in items if b'=' in item)


def test_a_forked_node_has_its_args_env_logs_cpus_and_exit_code(tmp_path):
    from conftest import Probe
    cpu = min(os.sched_getaffinity(0))
    with Graph(log_dir=tmp_path, fork=True) as graph:
        server = graph._server.proc
        node = graph.add('signal_source', ['-p', 'rate_hz:=20.0', '-r', '/signal_source/level:=/fork/level'],
                         cpus={cpu})
        graph.start()
        assert isinstance(node.proc, ForkedChild) and server.poll() == 0        # start() closed the server
        assert _ppid(node.proc.pid) == os.getpid()                              # ours to wait for and signal
        assert os.sched_getaffinity(node.proc.pid) == {cpu}
        env = _environ(node.proc.pid)
        assert env['ROS_DOMAIN_ID'] == str(graph.domain_id) and env == node.env
        assert os.getsid(node.proc.pid) == node.proc.pid                        # a session of its own
        probe = Probe(graph.domain_id)
        try:
            levels = probe.collect(Float64, '/fork/level', 10)                  # the remap reached rclpy
            probe.spin_until(lambda: levels, 60.0, 'a level on /fork/level', processes=[node])
        finally:
            probe.close()
        # its log, in its own files; the line may land after the first level arrives, so wait for it
        assert node.stdout_path.parent == tmp_path
        deadline = time.monotonic() + 30.0
        while 'static source' not in node.output() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert 'static source' in node.output(), node.output()
        with pytest.raises(subprocess.TimeoutExpired):
            node.proc.wait(0.05)                                                # still running
        assert node.stop(signal.SIGINT, timeout=30.0) == 0


def test_a_forked_node_refusing_a_parameter_exits_2_with_its_reason(tmp_path):
    with Graph(log_dir=tmp_path, fork=True) as graph:
        node = graph.add('signal_source', ['-p', 'rate_hz:=-1.0'])
        graph.start()
        assert isinstance(node.proc, ForkedChild)
        assert node.proc.wait(60.0) == 2
        assert "error: parameter 'rate_hz'" in node.output()


def test_preloaded_executables_start_and_unknown_names_are_skipped(tmp_path):
    with Graph(log_dir=tmp_path, fork=True, preload=('no_such_node', 'signal_source')) as graph:
        node = graph.add('signal_source', ['-p', 'rate_hz:=-1.0'])
        graph.start()
        assert isinstance(node.proc, ForkedChild) and node.proc.wait(60.0) == 2


def test_raw_commands_and_nodes_added_after_start_are_fresh_processes(tmp_path):
    with Graph(log_dir=tmp_path, fork=True) as graph:
        raw = graph.add('raw', cmd=[sys.executable, '-c', 'print("hello")'])
        graph.start()
        late = graph.add('signal_source', ['-p', 'rate_hz:=-1.0'])             # the server is gone by now
        graph.start()
        assert isinstance(raw.proc, subprocess.Popen) and isinstance(late.proc, subprocess.Popen)
        assert raw.proc.wait(60) == 0 and late.proc.wait(60) == 2
        assert 'hello' in raw.output()


def test_the_server_starts_no_middleware_before_it_forks(tmp_path):
    """Fast DDS must come up in each child, never in the server: its maps have no DDS shared memory
    and it runs no more than the library threads an import starts (BLAS, tracing)."""
    with Graph(log_dir=tmp_path, fork=True) as graph:
        server = graph._server
        node = graph.add('signal_source', ['-p', 'rate_hz:=20.0'])
        node.start()                                                            # the server stays meanwhile
        from antenna_es.launch import wait_for
        wait_for(lambda: 'static source' in node.output(), 60.0, 'the node to start', processes=[node])
        maps = Path(f'/proc/{server.proc.pid}/maps').read_text()
        assert '/dev/shm/fastrtps_' not in maps and 'libfastrtps' in maps       # loaded, not initialised
        child_maps = Path(f'/proc/{node.proc.pid}/maps').read_text()
        assert '/dev/shm/fastrtps_' in child_maps                               # the child's own transport
        assert len(os.listdir(f'/proc/{server.proc.pid}/task')) < len(os.listdir(f'/proc/{node.proc.pid}/task'))
