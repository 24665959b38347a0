"""Start and stop a graph of node processes, the way a ROS 2 launch file would.

Used by ``antenna-es run`` and by the integration tests.  Every graph gets its
own ROS domain on localhost (:func:`lease_domain`: a free ``ROS_DOMAIN_ID``,
held by a file lock for the graph's lifetime so parallel runs never share
one) and ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``; on request a Fast DDS
profile that discovers and acknowledges promptly (:data:`FAST_DDS_PROFILE`).
Waits are bounded; a node that dies is reported with its stderr.  On request
(``Graph(fork=True)``) this package's node executables are forked from a fork
server that imported them once (:mod:`antenna_es.forkserver`) instead of each
starting a fresh interpreter.  No rclpy import here.
"""
from __future__ import annotations

import fcntl
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Mapping

from antenna_es.errors import AntennaEsError
from antenna_es.forkserver import ForkedChild, ForkServer, subreaper_supported

# Valid Linux domain ids with the default port mapping are 0..101 and 215..232.
DOMAIN_RANGE = range(1, 102)
#: the process whose graph a node belongs to; the node stops as on SIGTERM once that process is gone
GRAPH_PID_VAR = 'ANTENNA_ES_GRAPH_PID'
LOCK_DIR = Path(tempfile.gettempdir()) / 'antenna_es_domains'
#: Environment variables through which Fast DDS reads XML profiles; a user's own file wins over ours.
PROFILE_VARS = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')
#: Fast DDS defaults announce a participant 5 times in 0.5 s and then every 3 s, so a node that comes
#: up after a peer's announcements waits for the next round; and a reliable writer's heartbeat comes
#: every 3 s, so ``wait_for_all_acked`` at exit (the plant's last sample, the controller's zero
#: command) would wait out its timeout.  Announce for 2 s and then every 0.5 s; heartbeat every 0.1 s.
FAST_DDS_PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="antenna_es_graph" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <initialAnnouncements>
            <count>40</count>
            <period><sec>0</sec><nanosec>50000000</nanosec></period>
          </initialAnnouncements>
          <leaseAnnouncement><sec>0</sec><nanosec>500000000</nanosec></leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
  <data_writer profile_name="antenna_es_graph_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>100000000</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
"""


class NodeFailed(AntennaEsError):
    """A node process exited early, or did not stop cleanly."""


@dataclass
class DomainLease:
    domain_id: int
    _fh: object = None

    def release(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def __enter__(self) -> 'DomainLease':
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def lease_domain(preferred: int | None = None) -> DomainLease:
    """Lock a ROS domain id no other antenna_es graph on this machine holds.

    ``preferred`` (e.g. from $ROS_DOMAIN_ID) is taken as is, without a lock.
    """
    if preferred is not None:
        return DomainLease(int(preferred))
    LOCK_DIR.mkdir(parents=True, exist_ok=True)
    start = (os.getpid() * 7) % len(DOMAIN_RANGE)
    ids = list(DOMAIN_RANGE)
    for i in range(len(ids)):
        domain = ids[(start + i) % len(ids)]
        fh = open(LOCK_DIR / f'{domain}.lock', 'w')
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            continue
        return DomainLease(domain, fh)
    raise AntennaEsError(f'no free ROS domain id in {DOMAIN_RANGE.start}..{DOMAIN_RANGE.stop - 1}')


def ros_env(domain_id: int, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """Environment for a node process in ``domain_id``, localhost discovery only."""
    env = dict(os.environ if base is None else base)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.pop('ROS_LOCALHOST_ONLY', None)
    env.setdefault('AMENT_PREFIX_PATH', sys.prefix)
    env['PYTHONUNBUFFERED'] = '1'
    env.setdefault('RCUTILS_COLORIZED_OUTPUT', '0')
    return env


def executable_command(executable: str) -> list[str]:
    """Command that starts a console script of this package (``plant_simulator`` ...)."""
    for cand in (Path(sys.prefix) / 'bin' / executable, Path(sys.prefix) / 'lib' / 'antenna_es' / executable):
        if cand.is_file() and os.access(cand, os.X_OK):
            return [str(cand)]
    found = shutil.which(executable)
    if found:
        return [found]
    return [sys.executable, '-m', f'antenna_es.nodes.{executable}']


@dataclass
class NodeProcess:
    """One node (or any command) running as its own OS process."""

    name: str
    cmd: list[str]
    env: dict[str, str]
    log_dir: Path
    proc: subprocess.Popen | ForkedChild | None = None
    returncode: int | None = None
    cpus: frozenset[int] | None = None      # CPU affinity of the process and all its threads (None: inherit)
    #: the fork server to start this node's executable from (None: a fresh process running ``cmd``)
    server: ForkServer | None = None
    executable: str | None = None

    @property
    def stdout_path(self) -> Path:
        return self.log_dir / f'{self.name}.out'

    @property
    def stderr_path(self) -> Path:
        return self.log_dir / f'{self.name}.err'

    def start(self) -> 'NodeProcess':
        self.log_dir.mkdir(parents=True, exist_ok=True)
        if self.server is not None and self.executable is not None:
            argv = [self.executable] + self.cmd[self.cmd.index('--ros-args'):]
            self.proc = self.server.spawn(self.executable, argv, self.env, self.stdout_path, self.stderr_path,
                                          self.cpus)
            if self.proc is not None:
                return self
        with open(self.stdout_path, 'wb') as out, open(self.stderr_path, 'wb') as err:
            cpus = self.cpus
            # set in the child before exec, so every thread the middleware starts inherits it
            pin = (lambda: os.sched_setaffinity(0, cpus)) if cpus else None
            self.proc = subprocess.Popen(self.cmd, env=self.env, stdout=out, stderr=err,
                                         stdin=subprocess.DEVNULL, start_new_session=True, preexec_fn=pin)
        return self

    def poll(self) -> int | None:
        if self.proc is None:
            return None
        rc = self.proc.poll()
        if rc is not None:
            self.returncode = rc
        return rc

    @property
    def alive(self) -> bool:
        return self.proc is not None and self.poll() is None

    def output(self) -> str:
        """stdout and stderr so far (rclpy logs go to stderr)."""
        parts = []
        for path in (self.stdout_path, self.stderr_path):
            if path.exists():
                parts.append(path.read_text(errors='replace'))
        return ''.join(parts)

    def send(self, sig: int) -> None:
        if self.alive:
            self.proc.send_signal(sig)

    def stop(self, sig: int = signal.SIGINT, timeout: float = 10.0) -> int:
        """Send ``sig``, wait up to ``timeout`` s, then SIGKILL; return the exit code."""
        if self.proc is None:
            raise NodeFailed(f'{self.name} was never started')
        if self.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5.0)
        self.returncode = self.proc.returncode
        return self.returncode

    def kill(self) -> None:
        if self.alive:
            self.proc.kill()
            self.proc.wait(5.0)

    def pin(self, cpus: set[int]) -> None:
        """Set the CPU affinity of every thread of the running process (threads it starts later
        inherit it), as ``taskset -a -p`` does."""
        if not self.alive:
            return
        done: set[int] = set()
        while True:                              # again while the middleware starts threads meanwhile
            try:
                tids = {int(t) for t in os.listdir(f'/proc/{self.proc.pid}/task')}
            except FileNotFoundError:
                return
            if tids <= done:
                break
            for tid in tids - done:
                try:
                    os.sched_setaffinity(tid, cpus)
                except ProcessLookupError:       # the thread ended meanwhile
                    pass
            done |= tids
        self.cpus = frozenset(cpus)

    def set_rt_priority(self, priority: int) -> str:
        """SCHED_FIFO ``priority`` for every thread of the running process (threads it starts later
        inherit it), as ``chrt -a -f -p`` does; the scheduling in words (``refused: ...`` when this
        process may not: it needs CAP_SYS_NICE)."""
        policy = os.SCHED_FIFO | getattr(os, 'SCHED_RESET_ON_FORK', 0)
        done: set[int] = set()
        while self.alive:                        # again while the middleware starts threads meanwhile
            try:
                tids = {int(t) for t in os.listdir(f'/proc/{self.proc.pid}/task')} - done
            except FileNotFoundError:
                break
            if not tids:
                return f'SCHED_FIFO {priority}'
            for tid in tids:
                try:
                    os.sched_setscheduler(tid, policy, os.sched_param(priority))
                except ProcessLookupError:       # the thread ended meanwhile
                    pass
                except OSError as exc:
                    return f'normal (SCHED_FIFO {priority} refused: {exc.strerror or exc})'
            done |= tids
        return 'normal (not running)'


def wait_for(condition: Callable[[], bool], timeout: float, what: str,
             interval: float = 0.02, processes: Iterable[NodeProcess] = ()) -> None:
    """Poll ``condition`` until true; raise after ``timeout`` s or if a process dies."""
    deadline = time.monotonic() + timeout
    procs = list(processes)
    while True:
        if condition():
            return
        for p in procs:
            if p.poll() is not None:
                raise NodeFailed(f'{p.name} exited with code {p.returncode} while waiting for {what}:\n'
                                 f'{p.output()[-4000:]}')
        if time.monotonic() > deadline:
            raise TimeoutError(f'timed out after {timeout:.1f} s waiting for {what}')
        time.sleep(interval)


@dataclass
class Graph:
    """Several node processes in one isolated ROS domain; a context manager.

    >>> with Graph() as g:                       # doctest: +SKIP
    ...     g.add('plant_simulator', ['-p', 'mode:=realtime'])
    ...     g.start()
    """

    domain_id: int | None = None
    log_dir: Path | None = None
    nodes: dict[str, NodeProcess] = field(default_factory=dict)
    #: give the nodes :data:`FAST_DDS_PROFILE` (unless the caller's environment names a profiles file)
    fast_dds: bool = False
    #: fork this package's node executables from a fork server (:mod:`antenna_es.forkserver`, started
    #: here at once, closed by :meth:`start`) instead of starting each in a fresh interpreter; raw ``cmd``
    #: nodes, and every node where Linux's child subreaper is not available, start as before
    fork: bool = False
    #: node executables the fork server imports as soon as it starts, before they are added
    preload: tuple[str, ...] = ()
    _lease: DomainLease | None = None
    _tmp: tempfile.TemporaryDirectory | None = None
    _server: ForkServer | None = None

    def __post_init__(self) -> None:
        self._lease = lease_domain(self.domain_id)
        self.domain_id = self._lease.domain_id
        if self.log_dir is None:
            self._tmp = tempfile.TemporaryDirectory(prefix='antenna_es_logs_')
            self.log_dir = Path(self._tmp.name)
        self.log_dir = Path(self.log_dir)
        if self.fork and subreaper_supported():
            self._server = ForkServer(self.env, self.log_dir, self.preload)

    @property
    def dds_profile(self) -> Path | None:
        """The Fast DDS profiles file the nodes get (written on first use), or None."""
        if not self.fast_dds or any(os.environ.get(var) for var in PROFILE_VARS):
            return None
        path = self.log_dir / 'fastdds_profile.xml'
        if not path.exists():
            self.log_dir.mkdir(parents=True, exist_ok=True)
            path.write_text(FAST_DDS_PROFILE)
        return path

    @property
    def env(self) -> dict[str, str]:
        env = ros_env(self.domain_id)
        env[GRAPH_PID_VAR] = str(os.getpid())    # its nodes stop when this process is gone (nodes.runtime)
        if self.dds_profile is not None:
            env['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(self.dds_profile)
        return env

    def add(self, executable: str, ros_args: list[str] | None = None, name: str | None = None,
            cmd: list[str] | None = None, cpus: set[int] | None = None, dds_profile: bool = True) -> NodeProcess:
        """Register a node: ``executable --ros-args <ros_args>`` (or a raw ``cmd``), optionally
        pinned to ``cpus`` (like ``taskset``); ``dds_profile=False``: without the graph's Fast DDS
        profile (a node that brings its own, as bag_recorder does)."""
        name = name or executable
        if name in self.nodes:
            raise AntennaEsError(f'node {name!r} added twice')
        forked = cmd is None and self._server is not None
        if cmd is None:
            cmd = executable_command(executable) + ['--ros-args'] + list(ros_args or [])
        env = self.env
        if not dds_profile and self.dds_profile is not None:
            env.pop('FASTRTPS_DEFAULT_PROFILES_FILE')
        node = NodeProcess(name, cmd, env, self.log_dir, cpus=frozenset(cpus) if cpus else None,
                           server=self._server if forked else None, executable=executable if forked else None)
        self.nodes[name] = node
        return node

    def start(self) -> None:
        """Start every node not yet started.  A fork server is closed afterwards (its memory is freed;
        nodes added later start as fresh processes)."""
        try:
            for node in self.nodes.values():
                if node.proc is None:
                    node.start()
        finally:
            if self._server is not None:
                self._server.close()
                self._server = None

    def check_alive(self) -> None:
        for node in self.nodes.values():
            if node.proc is not None and node.poll() is not None:
                raise NodeFailed(f'{node.name} exited with code {node.returncode}:\n{node.output()[-4000:]}')

    def stop(self, sig: int = signal.SIGINT, timeout: float = 10.0) -> dict[str, int]:
        """Stop every node (reverse order of adding); return their exit codes."""
        codes = {}
        for node in reversed(list(self.nodes.values())):
            if node.proc is not None:
                codes[node.name] = node.stop(sig, timeout)
        return codes

    def stop_together(self, names: Iterable[str], sig: int = signal.SIGINT, timeout: float = 10.0,
                      on_exit: Callable[[str], None] | None = None) -> dict[str, int]:
        """Send ``sig`` to the named nodes at once and wait for all of them (each SIGKILLed after
        ``timeout`` s); ``on_exit(name)`` as each one exits.  Their exit codes."""
        procs = [self.nodes[n] for n in names if n in self.nodes and self.nodes[n].proc is not None]
        for node in procs:
            node.send(sig)
        deadline = time.monotonic() + timeout
        waiting = list(procs)
        while waiting:
            for node in list(waiting):
                if node.poll() is not None:
                    waiting.remove(node)
                    if on_exit is not None:
                        on_exit(node.name)
            if waiting and time.monotonic() > deadline:
                for node in waiting:
                    node.kill()
                    node.poll()
                    if on_exit is not None:
                        on_exit(node.name)
                break
            if waiting:
                time.sleep(0.005)
        return {node.name: node.returncode for node in procs}

    def close(self) -> None:
        for node in self.nodes.values():
            if node.proc is not None:
                node.kill()
        if self._server is not None:
            self._server.close()
            self._server = None
        if self._lease is not None:
            self._lease.release()

    def __enter__(self) -> 'Graph':
        return self

    def __exit__(self, *exc) -> None:
        try:
            if any(n.alive for n in self.nodes.values()):
                self.stop(timeout=5.0)
        finally:
            self.close()
