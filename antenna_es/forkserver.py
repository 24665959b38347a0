"""A fork server for :class:`antenna_es.launch.Graph`: import the nodes once, fork each node process.

A fresh node process spends most of its start in imports (rclpy, numpy, the
node's modules) and in numba's first call of a cached kernel (its typing
set-up); with four nodes on two cores that was most of ``antenna-es run``'s
time to its first sample.  The server is one clean interpreter
(``python -m antenna_es.forkserver``, started by the graph, so nothing of the
caller's state is inherited) that imports what a node needs, loads the
compiled kernels, and then ``fork()``s one process per node.  Each child
takes its own arguments, environment (ROS domain, Fast DDS profile), log
files, CPU affinity and session, and runs the executable's ``main()``, which
calls ``rclpy.init``.  The server itself never initialises rclpy, so no DDS
participant, transport or middleware thread exists before a fork.

The node is forked through a short-lived intermediate process, so it is
re-parented to the graph's process, which marks itself a child subreaper
(``PR_SET_CHILD_SUBREAPER``) for the time of the request: the graph waits for
its exit code and signals it as it would a ``subprocess.Popen`` child.

Started as ``python -m antenna_es.forkserver [EXECUTABLE...]``: it imports
what every node needs and then the named executables' modules, serving any
request that comes in first.  Protocol: one JSON request per line on the server's stdin, one JSON reply per
line on its stdout (``{"pid": N}``; ``{"unknown": "..."}`` when the
executable is none of this package's nodes: the graph starts that one as a
fresh process; ``{"error": "..."}``).  The server's own output goes to its stderr.  No rclpy import
in the graph's process: this module imports it only inside the server.
"""
from __future__ import annotations

import ctypes
import json
import os
import select
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Iterable

from antenna_es.errors import AntennaEsError

#: s for the server to fork a node, its imports included (a fresh interpreter has no such limit either)
SPAWN_TIMEOUT = 120.0
PR_SET_CHILD_SUBREAPER = 36
PR_GET_CHILD_SUBREAPER = 37
#: What every node imports, loaded as soon as the server starts (while the graph writes its files).
COMMON = ('rclpy', 'rclpy.executors', 'antenna_es.nodes.runtime', 'antenna_es.nodes.params',
          'antenna_es.nodes.specs', 'antenna_es.nodes.diagnostics', 'antenna_es.nodes.rclpy_private')


class ForkServerError(AntennaEsError):
    """The fork server could not start a node (it died or answered nonsense)."""


# -- the graph's side ----------------------------------------------------------------------------

def _libc() -> Any:
    return ctypes.CDLL(None, use_errno=True)


def subreaper_supported() -> bool:
    """True where this process can be made a child subreaper (Linux ≥ 3.4)."""
    if not sys.platform.startswith('linux'):
        return False
    try:
        flag = ctypes.c_int(0)
        return _libc().prctl(PR_GET_CHILD_SUBREAPER, ctypes.byref(flag), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


class _Subreaper:
    """This process is a child subreaper inside the ``with`` block (then as before)."""

    def __enter__(self) -> '_Subreaper':
        libc = _libc()
        flag = ctypes.c_int(0)
        libc.prctl(PR_GET_CHILD_SUBREAPER, ctypes.byref(flag), 0, 0, 0)
        self._before = flag.value
        if libc.prctl(PR_SET_CHILD_SUBREAPER, 1, 0, 0, 0) != 0:
            raise ForkServerError(f'prctl(PR_SET_CHILD_SUBREAPER) failed: {os.strerror(ctypes.get_errno())}')
        return self

    def __exit__(self, *exc: Any) -> None:
        _libc().prctl(PR_SET_CHILD_SUBREAPER, self._before, 0, 0, 0)


class ForkedChild:
    """A forked node process that is this process's child: the part of ``subprocess.Popen``'s
    interface that :class:`antenna_es.launch.NodeProcess` uses (``pid``, ``returncode``, ``poll``,
    ``wait``, ``send_signal``, ``terminate``, ``kill``)."""

    def __init__(self, pid: int, args: list[str]) -> None:
        self.pid = pid
        self.args = args
        self.returncode: int | None = None
        try:
            self._fd: int | None = os.pidfd_open(pid)
        except (AttributeError, OSError):        # no pidfd (Linux < 5.3): wait() polls
            self._fd = None

    def poll(self) -> int | None:
        if self.returncode is None:
            try:
                pid, status = os.waitpid(self.pid, os.WNOHANG)
            except ChildProcessError:            # reaped by someone else: the code is lost
                self.returncode = 255
            else:
                if pid:
                    self.returncode = os.waitstatus_to_exitcode(status)
            if self.returncode is not None and self._fd is not None:
                os.close(self._fd)
                self._fd = None
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        deadline = None if timeout is None else time.monotonic() + timeout
        while self.poll() is None:
            left = None if deadline is None else deadline - time.monotonic()
            if left is not None and left <= 0:
                raise subprocess.TimeoutExpired(self.args, timeout)
            if self._fd is not None:             # readable once the process has exited
                select.select([self._fd], [], [], left)
            else:
                time.sleep(0.005 if left is None else min(0.005, left))
        return self.returncode

    def send_signal(self, sig: int) -> None:
        if self.poll() is None:                  # not yet reaped, so the pid is still this process's
            os.kill(self.pid, sig)

    def terminate(self) -> None:
        self.send_signal(signal.SIGTERM)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)

    def __del__(self) -> None:
        if getattr(self, '_fd', None) is not None:
            os.close(self._fd)


class ForkServer:
    """The graph's handle on one server process (started at once, so that its imports overlap with
    the caller's own work; ``preload``: the executables it imports meanwhile); :meth:`spawn` forks a
    node from it."""

    def __init__(self, env: dict[str, str], log_dir: Path, preload: Iterable[str] = ()) -> None:
        log_dir.mkdir(parents=True, exist_ok=True)
        self.stderr_path = log_dir / 'forkserver.err'
        with open(self.stderr_path, 'wb') as err:
            self.proc = subprocess.Popen([sys.executable, '-m', 'antenna_es.forkserver', *preload], env=env,
                                         stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=err,
                                         start_new_session=True)

    def spawn(self, executable: str, argv: list[str], env: dict[str, str], stdout: Path, stderr: Path,
              cpus: frozenset[int] | None) -> ForkedChild | None:
        """Fork ``executable``'s ``main()`` with ``sys.argv = argv``; None if the server does not
        know the executable (start it as a fresh process then)."""
        request = {'executable': executable, 'argv': argv, 'env': env, 'cwd': os.getcwd(),
                   'stdout': str(stdout), 'stderr': str(stderr), 'cpus': sorted(cpus) if cpus else None}
        with _Subreaper():                       # the node is re-parented to us as its intermediate exits
            try:
                self.proc.stdin.write(json.dumps(request).encode() + b'\n')
                self.proc.stdin.flush()
                ready = select.select([self.proc.stdout], [], [], SPAWN_TIMEOUT)[0]
                line = self.proc.stdout.readline() if ready else None
            except (BrokenPipeError, OSError):
                line = b''
        if line is None:
            raise ForkServerError(f'the fork server did not start {executable} within {SPAWN_TIMEOUT:g} s '
                                  f'(its log: {self.stderr_path})')
        if not line:
            raise ForkServerError(f'the fork server exited (code {self.proc.poll()}) before starting {executable}: '
                                  f'{self.stderr_path.read_text(errors="replace")[-2000:]}')
        reply = json.loads(line)
        if 'unknown' in reply:
            return None
        if 'pid' not in reply:
            raise ForkServerError(f'the fork server could not start {executable}: {reply.get("error")}')
        pid = int(reply['pid'])
        if _ppid(pid) != os.getpid():            # without it, its exit code could not be waited for
            raise ForkServerError(f'{executable} (pid {pid}) was not re-parented to this process')
        return ForkedChild(pid, argv)

    def close(self) -> None:
        if self.proc.poll() is None:
            try:
                self.proc.stdin.close()          # end of requests: the server exits
                self.proc.wait(2.0)
            except (OSError, subprocess.TimeoutExpired):
                self.proc.kill()
                self.proc.wait(2.0)
        for stream in (self.proc.stdin, self.proc.stdout):
            try:
                stream.close()
            except OSError:
                pass


def _ppid(pid: int) -> int | None:
    try:
        return int(Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[1])
    except (OSError, IndexError, ValueError):
        return None


# -- the server's side ---------------------------------------------------------------------------

def _entry_points() -> dict[str, str]:
    """This package's node executables: name → ``module:function`` (its console scripts)."""
    from importlib.metadata import PackageNotFoundError, distribution
    try:
        eps = distribution('antenna_es').entry_points
    except PackageNotFoundError:
        return {}
    return {ep.name: ep.value for ep in eps if ep.group == 'console_scripts'
            and ep.value.startswith('antenna_es.nodes.')}


def _warm_kernels() -> None:
    """Load the compiled law and RK4 kernels now (numba's typing set-up, once for every child)."""
    import numpy as np

    from antenna_es.core.es_law import ESController, ESParams
    from antenna_es.core.plant import PlantParams
    from antenna_es.core.power import PowerParams
    from antenna_es.core.simulator import PlantSimulation
    ESController(ESParams()).warm_up()
    PlantSimulation(PlantParams(), PowerParams(), 500.0, 1000.0, np.zeros(2), np.zeros(2), 0)


class _Server:
    def __init__(self, protocol: tuple[int, ...]) -> None:
        self.protocol = protocol                 # the request and reply pipes, closed in every child
        self.entries = _entry_points()
        self.loaded: dict[str, Any] = {}
        self.failed: dict[str, str] = {}
        self.warm = False

    def load(self, target: str) -> None:
        """Import ``module:function`` (and load the kernels if the module runs the law or the plant)."""
        import importlib
        import traceback
        if target in self.loaded or target in self.failed:
            return
        module, _, func = target.partition(':')
        try:
            self.loaded[target] = getattr(importlib.import_module(module), func)
            if not self.warm and ('antenna_es.core.controller' in sys.modules
                                  or 'antenna_es.core.simulator' in sys.modules):
                _warm_kernels()
                self.warm = True
        except Exception:                        # the child reports it, as a fresh process would
            self.failed[target] = traceback.format_exc()

    def spawn(self, req: dict[str, Any]) -> dict[str, Any]:
        target = self.entries.get(req['executable'])
        if target is None:
            return {'unknown': f'{req["executable"]} is not a node executable of antenna_es'}
        self.load(target)
        import gc
        gc.collect()
        gc.freeze()                              # the children share these pages instead of copying them
        for stream in (sys.stdout, sys.stderr):
            stream.flush()
        r, w = os.pipe()
        middle = os.fork()
        if middle == 0:                          # the intermediate: fork the node, say its pid, exit
            try:
                os.close(r)
                pid = os.fork()
                if pid == 0:
                    for fd in (w, *self.protocol):
                        os.close(fd)
                    _run_child(req, self.loaded.get(target), self.failed.get(target))
                os.write(w, str(pid).encode())
            finally:
                os._exit(0)
        os.close(w)
        data = b''
        while chunk := os.read(r, 64):
            data += chunk
        os.close(r)
        os.waitpid(middle, 0)                    # the node is re-parented once the intermediate is gone
        return {'pid': int(data)} if data else {'error': 'fork failed'}


def _run_child(req: dict[str, Any], main: Any, failure: str | None) -> None:
    """In the forked node: its session, files, environment, CPUs and arguments; then ``main()``."""
    code = 1
    try:
        os.setsid()
        fds = [os.open(os.devnull, os.O_RDONLY),
               os.open(req['stdout'], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644),
               os.open(req['stderr'], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)]
        for target, fd in enumerate(fds):        # replaces the server's request and reply pipes too
            os.dup2(fd, target)
            os.close(fd)
        os.chdir(req['cwd'])
        os.environ.clear()
        os.environ.update(req['env'])
        if req['cpus']:
            os.sched_setaffinity(0, set(req['cpus']))
        signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        sys.argv = list(req['argv'])
        if failure is not None:
            sys.stderr.write(failure)
        else:
            result = main()                      # a node's main() ends the process itself (exit_process)
            code = result if isinstance(result, int) else 0
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    except BaseException:                        # noqa: BLE001 - as a fresh interpreter would report it
        import traceback
        traceback.print_exc()
    finally:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
        os._exit(code)


class _Requests:
    """Lines from the request pipe, read straight from its fd (so ``pending`` can ask select)."""

    def __init__(self, fd: int) -> None:
        self.fd = fd
        self.buffer = b''

    def pending(self) -> bool:
        return b'\n' in self.buffer or bool(select.select([self.fd], [], [], 0)[0])

    def next(self) -> bytes | None:
        """The next line (blocking); None at the end."""
        while b'\n' not in self.buffer:
            chunk = os.read(self.fd, 65536)
            if not chunk:
                return None
            self.buffer += chunk
        line, self.buffer = self.buffer.split(b'\n', 1)
        return line


def serve(preload: list[str]) -> int:
    """The server's loop: requests on stdin until it closes.  ``preload``: executables to import (and
    warm) meanwhile, in order, each after any request that came in first."""
    protocol = (os.dup(0), os.dup(1))
    requests = _Requests(protocol[0])
    # closefd=False: a child closes these fds itself, and no file object may close a reused number
    replies = os.fdopen(protocol[1], 'wb', closefd=False)
    null = os.open(os.devnull, os.O_RDONLY)
    os.dup2(null, 0)
    os.dup2(2, 1)                                # a stray print must not corrupt the replies
    os.close(null)
    signal.signal(signal.SIGINT, signal.SIG_IGN)     # the graph stops its nodes; the server just ends
    import importlib
    for module in COMMON:
        importlib.import_module(module)
    server = _Server(protocol)
    while True:
        if preload and not requests.pending():
            target = server.entries.get(preload.pop(0))
            if target is not None:
                server.load(target)
            continue
        line = requests.next()
        if line is None:
            return 0
        try:
            reply = server.spawn(json.loads(line))
        except Exception as exc:                 # noqa: BLE001 - answer, so the graph is not left waiting
            reply = {'error': f'{type(exc).__name__}: {exc}'}
        replies.write(json.dumps(reply).encode() + b'\n')
        replies.flush()


if __name__ == '__main__':
    code = serve(sys.argv[1:])
    sys.stderr.flush()
    os._exit(code)                               # without the interpreter's teardown of numba and rclpy
