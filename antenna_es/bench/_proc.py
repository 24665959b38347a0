"""What the benchmarks read from Linux's /proc: host CPU steal, a process's memory, CPU time and children.

Each reader returns None (or raises, where the caller cannot go on without it) rather than a made-up
zero when /proc has no such reading.
"""
from __future__ import annotations

import os

__all__ = ['children', 'cmdline', 'cpu_seconds', 'cpu_times', 'node_pid', 'status_kib', 'steal_percent']


def cpu_times(cpus: set[int] | None = None) -> tuple[int, int] | None:
    """(steal, total) jiffies from /proc/stat of all CPUs, or summed over ``cpus`` (None where there
    is no such reading)."""
    names = {'cpu'} if cpus is None else {f'cpu{c}' for c in cpus}
    steal = total = 0
    found = 0
    try:
        with open('/proc/stat') as fh:
            for line in fh:
                parts = line.split()
                if parts and parts[0] in names:
                    fields = [int(v) for v in parts[1:]]
                    steal += fields[7] if len(fields) > 7 else 0
                    total += sum(fields[:8])
                    found += 1
    except (OSError, ValueError):
        return None
    return (steal, total) if found == len(names) else None


def steal_percent(before: tuple[int, int] | None, after: tuple[int, int] | None) -> float | None:
    """Share of CPU time the hypervisor took between two :func:`cpu_times` readings, %."""
    if before is None or after is None or after[1] <= before[1]:
        return None
    return 100.0 * (after[0] - before[0]) / (after[1] - before[1])


def status_kib(pid: int, keys: tuple[str, ...] = ('VmRSS', 'VmHWM')) -> dict[str, int]:
    """``/proc/<pid>/status`` memory fields (KiB); raises ``OSError`` if the process is gone."""
    out = {}
    with open(f'/proc/{pid}/status') as fh:
        for line in fh:
            key, _, rest = line.partition(':')
            if key in keys:
                out[key] = int(rest.split()[0])
    return out


def cpu_seconds(pid: int) -> float | None:
    """User + system CPU time of a process so far, s (None if it is gone)."""
    try:
        with open(f'/proc/{pid}/stat') as fh:
            fields = fh.read().rsplit(')', 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')
    except (OSError, IndexError, ValueError):
        return None


def cmdline(pid: int) -> list[str]:
    """The command line of ``pid``, one string an argument."""
    with open(f'/proc/{pid}/cmdline', 'rb') as fh:
        return [a.decode(errors='replace') for a in fh.read().split(b'\0') if a]


def children(pid: int) -> list[int]:
    """The PIDs of ``pid``'s child processes (none if it is gone)."""
    try:
        with open(f'/proc/{pid}/task/{pid}/children') as fh:
            return [int(c) for c in fh.read().split()]
    except OSError:
        return []


def _runs(pid: int, executable: str) -> bool:
    """True if ``pid`` is a Python process whose command line runs the node ``executable``."""
    try:
        argv = cmdline(pid)
        exe = os.path.basename(os.readlink(f'/proc/{pid}/exe'))
    except OSError:
        return False
    names = {os.path.basename(a) for a in argv} | {a.rsplit('.', 1)[-1] for a in argv}
    return exe.startswith('python') and executable in names


def node_pid(pid: int, executable: str) -> int:
    """The PID of the Python process that runs ``executable``, starting from the launched ``pid``.

    Raises :class:`~antenna_es.bench.BenchError` naming the node if neither ``pid`` nor a descendant
    is that process.
    """
    from antenna_es.bench import BenchError
    for child in children(pid):                    # a launcher that spawns instead of exec'ing
        if _runs(child, executable):
            return node_pid(child, executable)
    if _runs(pid, executable):
        return pid
    raise BenchError(f'{executable}: PID {pid} ({" ".join(cmdline(pid))[:200]!r}) is not the Python '
                       f'process running the node')
