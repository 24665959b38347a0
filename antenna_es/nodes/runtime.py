"""Process runtime of every antenna_es node: main(), signals and shutdown, loop timing, stamps.

:func:`run_node` is the rclpy ``main()`` idiom with our own SIGINT/SIGTERM
handlers (``SignalHandlerOptions.NO``), so a node can still publish on the way
out (the controller's zero command) and exits 0; a bad parameter exits 2.
"""
from __future__ import annotations

import atexit
import gc
import math
import os
import select
import signal
import sys
import threading
import time
from typing import Any, Callable, Iterable, NoReturn

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from antenna_es.errors import AntennaEsError, ConfigError

__all__ = ['LOCKSTEP_SERVICE_PERIOD', 'NodeError', 'SERVICE_PERIOD', 'Stopper', 'WallRate', 'exit_process',
           'readers_short', 'run_node', 'seconds_from_stamp', 'set_rt_priority', 'split_seconds', 'stamp_from_seconds',
           'wait_until_ready']


class NodeError(AntennaEsError):
    """A node cannot go on (e.g. its peers never appeared); logged, exit code 1."""


class Stopper:
    """SIGINT/SIGTERM → a stop request (a second signal interrupts at once)."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self._guards: list[Any] = []
        signal.signal(signal.SIGINT, self._handler)
        signal.signal(signal.SIGTERM, self._handler)

    def _handler(self, signum: int, _frame: Any) -> None:
        if self.signum is not None:
            raise KeyboardInterrupt
        self.signum = signum
        for guard in self._guards:
            guard.trigger()

    def attach(self, guard: Any) -> None:
        """Trigger ``guard`` (an rclpy GuardCondition) on the stop request, to wake a wait."""
        self._guards.append(guard)

    @property
    def stopped(self) -> bool:
        return self.signum is not None


def stop_with_graph(var: str = 'ANTENNA_ES_GRAPH_PID') -> bool:
    """A node started by a graph (``$ANTENNA_ES_GRAPH_PID``, set by antenna_es.launch.Graph) sends itself
    SIGTERM, its normal stop, once that process is gone: a killed ``antenna-es run`` or test leaves no node
    behind in a domain id another graph may lease next.  True if a watch was started."""
    text = os.environ.get(var, '')
    if not text.isdigit():
        return False
    try:
        fd = os.pidfd_open(int(text))
    except ProcessLookupError:
        fd = None                           # gone already
    except OSError:                         # no pidfd here: no watch
        return False

    def watch() -> None:
        if fd is not None:
            select.select([fd], [], [])     # readable once the process has exited
        os.kill(os.getpid(), signal.SIGTERM)

    threading.Thread(target=watch, name='graph-watch', daemon=True).start()
    return True


def run_node(factory: Callable[[Stopper], Node], args: list[str] | None = None) -> int:
    """``main()`` of every antenna_es node.

    ``factory(stopper)`` builds the node (a :class:`ConfigError` → one
    ``error:`` line, exit 2).  If the node has ``run(executor, stopper)`` that
    is its main loop, else it is spun until a signal.  ``node.on_exit()``
    (if any) runs before the node is destroyed; the exit code is 0 on
    SIGINT/SIGTERM, 1 on :class:`NodeError`, 2 on a ConfigError from ``run``.
    """
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:        # unparsable --ros-args (rclpy raises RCLError)
        print(f'error: bad command-line arguments: {str(exc).splitlines()[0]}', file=sys.stderr)
        return 2
    stopper = Stopper()
    stop_with_graph()
    try:
        node = factory(stopper)
    except ConfigError as exc:
        print(f'error: {exc}', file=sys.stderr, flush=True)
        rclpy.try_shutdown()
        return 2
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    # Everything built so far (modules, messages, numpy, the node) lives as long as the process:
    # move it out of the collector's reach, so the periodic full collections of a long run do not
    # rescan it (each was a multi-millisecond stall in the control loop).
    gc.collect()
    gc.freeze()
    code = 0
    try:
        if hasattr(node, 'run'):
            node.run(executor, stopper)
        else:
            while not stopper.stopped:
                executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ConfigError as exc:          # bad input found while running (e.g. a damaged bag): as at start
        print(f'error: {exc}', file=sys.stderr, flush=True)
        code = 2
    except AntennaEsError as exc:       # NodeError, or the core's (a diverged plant)
        node.get_logger().error(str(exc))
        code = 1
    finally:
        try:
            if hasattr(node, 'on_exit'):
                node.on_exit()
        except Exception as exc:            # never lose the exit code to a failed goodbye
            print(f'warning: {node.get_name()}: on exit: {type(exc).__name__}: {exc}', file=sys.stderr)
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown()
    return code


def split_seconds(seconds: float) -> tuple[int, int]:
    """``seconds`` as builtin_interfaces/Time (sec, nanosec)."""
    sec = math.floor(seconds)
    return int(sec), min(int(round((seconds - sec) * 1e9)), 999_999_999)


def stamp_from_seconds(msg_stamp: Any, seconds: float) -> None:
    """Write ``seconds`` into a builtin_interfaces/Time in place (no allocation)."""
    msg_stamp.sec, msg_stamp.nanosec = split_seconds(seconds)


def seconds_from_stamp(msg_stamp: Any) -> float:
    """A builtin_interfaces/Time as seconds (the inverse of :func:`stamp_from_seconds`)."""
    return msg_stamp.sec + msg_stamp.nanosec * 1e-9


class WallRate:
    """Helper for 'do this about every ``period`` s of wall time' inside a busy loop."""

    def __init__(self, period: float) -> None:
        self.period = period
        self._next = time.monotonic() + period

    def due(self) -> bool:
        now = time.monotonic()
        if now >= self._next:
            self._next = now + self.period
            return True
        return False


#: How often the hot loops hand the executor a turn (parameter services, diagnostics, slow topics):
#: an executor round rebuilds its wait set, so not every step.  The lockstep pair's loops, where every
#: turn stalls the round trip, and the realtime plant's, where a command that arrives during a turn is
#: taken (and stamped) after it, turn it less often (still well within a second for a request).
SERVICE_PERIOD = 0.05
LOCKSTEP_SERVICE_PERIOD = 0.2


def readers_short(wanted: Iterable[tuple[Any, int]]) -> list[tuple[str, int, int]]:
    """``(topic, wanted, matched)`` of each ``(publisher, wanted)`` whose writer has matched fewer
    readers than wanted (``wait_subscribers``).  The count is the writer's own; a graph query can
    list a reader the writer has not matched yet.  A None publisher or a zero want is skipped."""
    short = []
    for pub, want in wanted:
        if pub is not None and want:
            have = pub.get_subscription_count()
            if have < want:
                short.append((pub.topic_name, want, have))
    return short


def wait_until_ready(executor: Any, stopper: Stopper, missing: Callable[[], list[str]], logger: Any,
                     timeout: float | None = None, what: str = 'waiting for') -> bool:
    """Turn ``executor`` until ``missing()`` (what is still awaited, in words) is empty: True; False
    if stopped first; :class:`NodeError` after ``timeout`` s (None: no limit)."""
    deadline = None if timeout is None else time.monotonic() + timeout
    while not stopper.stopped:
        lacking = missing()
        if not lacking:
            return True
        if deadline is not None and time.monotonic() > deadline:
            raise NodeError(f'{what}: after {timeout:g} s still waiting for {"; ".join(lacking)}')
        logger.info(f'{what} ' + ', '.join(lacking), throttle_duration_sec=5.0)
        executor.spin_once(timeout_sec=0.01)
    return False


def set_rt_priority(logger: Any, priority: int, what: str = 'control loop') -> str:
    """SCHED_FIFO ``priority`` (1-99) for every thread of this process (the loop's and the
    middleware's, which deliver its messages; as ``chrt -a -p``), as a gimbal computer's control loop
    runs; threads started later inherit it, child processes do not.  A refusal (no CAP_SYS_NICE, no
    rtprio limit) is a warning, not an error.  0: normal scheduling.  Returns the scheduling in
    words, for the diagnostics (``scheduling``)."""
    if priority <= 0:
        return 'normal (rt_priority 0)'
    policy = os.SCHED_FIFO | getattr(os, 'SCHED_RESET_ON_FORK', 0)
    try:
        tids = sorted(int(t) for t in os.listdir('/proc/self/task'))
    except OSError:                          # no /proc: this thread only
        tids = [0]
    done: list[int] = []
    try:
        for tid in tids:
            try:
                os.sched_setscheduler(tid, policy, os.sched_param(priority))
                done.append(tid)
            except ProcessLookupError:       # the thread ended meanwhile
                pass
    except (OSError, AttributeError) as exc:
        for tid in done:                     # all or none
            try:
                os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
            except OSError:
                pass
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        logger.warning(f'rt_priority {priority} refused ({reason}): SCHED_FIFO needs CAP_SYS_NICE (root) or an '
                       f'rtprio limit of at least {priority} (/etc/security/limits.conf, docs/gimbal.md); the '
                       f'{what} runs with normal scheduling')
        return f'normal (rt_priority {priority} refused: {reason})'
    logger.info(f'{what} runs SCHED_FIFO priority {priority} ({len(done)} threads)')
    return f'SCHED_FIFO {priority}'


def exit_process(code: int) -> NoReturn:
    """End a node executable now with ``code``: exit handlers run and output is flushed, but the
    interpreter's teardown (module by module, numba's and the middleware's) is skipped: the node
    has said goodbye, so nothing is lost by it.  Not for in-process use."""
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(code)
