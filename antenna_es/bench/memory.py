"""``bench memory``: each node's resident memory over a long realtime SIL run (issue 8).

The realtime paper graph of :mod:`antenna_es.bench.realtime` (plant_simulator
``mode:=realtime``, signal_source, es_controller ``trigger:=timer`` at 500 Hz,
bag_recorder) runs for 10 min (quick: 20 s) after it is connected.  Once a
second each node process's ``VmRSS`` is read from ``/proc/<pid>/status``;
``VmHWM`` (the kernel's high-water mark) is read at the end, before the stop.

* baseline: the start-up RSS, the first sample at least :data:`SETTLE_S` after
  the graph is connected (controller up, plant received the source direction,
  recorder recording);
* figure: the peak sampled RSS from the baseline on; goal flat, at most
  :data:`GROWTH_LIMIT` x the baseline.

The console scripts re-exec Python once at start (the ROS wheels' ``.pth``
hook uses ``os.execve``, so the PID stays the same); :func:`~antenna_es.bench._proc.node_pid` checks
that the PID read is the Python process running the node and follows a child
process instead if a launcher ever spawns one.
"""
from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from antenna_es.bench import BenchError, Row, benchmark, row
from antenna_es.bench._proc import node_pid, status_kib
from antenna_es.bench.realtime import RATE_HZ, add_realtime_graph

#: Seconds after the graph is connected before the baseline sample (imports, discovery, first buffers).
SETTLE_S = 5.0
#: Sampling period of VmRSS (s).
SAMPLE_S = 1.0
#: "Flat": peak RSS at most this many times the start-up RSS.
GROWTH_LIMIT = 1.10
NODES = ('plant_simulator', 'signal_source', 'es_controller', 'bag_recorder')


@dataclass
class Trace:
    """One node's memory over the run (KiB)."""

    pid: int
    t: list[float] = field(default_factory=list)       # s since connected
    rss: list[int] = field(default_factory=list)
    hwm_end: int = 0

    def baseline(self) -> int:
        return next(r for t, r in zip(self.t, self.rss) if t >= SETTLE_S)

    def peak(self) -> int:
        return max(r for t, r in zip(self.t, self.rss) if t >= SETTLE_S)


def measure(duration: float, rate_hz: float = RATE_HZ) -> dict[str, Trace]:
    """Run the realtime graph ``duration`` s after it is connected; each node's memory trace."""
    from antenna_es.launch import Graph, wait_for
    if duration <= SETTLE_S:
        raise ValueError(f'duration {duration:g} s must exceed the {SETTLE_S:g} s settle time')
    with tempfile.TemporaryDirectory(prefix='antenna_es_mem_') as tmp, Graph() as g:
        nodes = add_realtime_graph(g, Path(tmp) / 'bag', rate_hz)
        g.start()
        procs = list(nodes.values())
        ready = {'es_controller': 'ES law on', 'plant_simulator': 'source direction',
                 'bag_recorder': 'recording '}
        wait_for(lambda: all(text in nodes[n].output() for n, text in ready.items()), 30.0,
                 'the realtime graph connected', processes=procs)
        traces = {n: Trace(node_pid(nodes[n].proc.pid, n)) for n in NODES}
        t0 = time.monotonic()
        k = 0
        while True:
            g.check_alive()
            now = time.monotonic() - t0
            last = now >= duration
            for tr in traces.values():
                mem = status_kib(tr.pid)
                tr.t.append(now)
                tr.rss.append(mem['VmRSS'])
                if last:
                    tr.hwm_end = mem['VmHWM']
            if last:
                break
            k += 1
            time.sleep(max(0.0, t0 + min(k * SAMPLE_S, duration) - time.monotonic()))   # paces the sampling
        codes = g.stop()
        if any(codes.values()):
            raise BenchError(f'realtime graph exit codes {codes}')
    return traces


@benchmark('memory')
def bench_memory(quick: bool) -> list[Row]:
    """Each node's resident memory over a long realtime SIL run: flat against its start-up RSS."""
    duration = 20.0 if quick else 600.0
    traces = measure(duration)
    mib = 1.0 / 1024.0
    rows = []
    for name, tr in traces.items():
        base, peak = tr.baseline() * mib, tr.peak() * mib
        where = f'{duration:.0f} s realtime graph + recorder, VmRSS every {SAMPLE_S:g} s'
        label = f'start-up RSS ({SETTLE_S:g} s after connected)'
        rows += [
            row('memory', f'{name} peak RSS ({where})', peak, 'MiB', base, label,
                f'flat (<= {GROWTH_LIMIT:.2f} x start-up)', peak <= GROWTH_LIMIT * base),
            row('memory', f'{name} VmHWM at the end (includes start-up)', tr.hwm_end * mib, 'MiB', base, label,
                'report', None),
        ]
    return rows


if __name__ == '__main__':
    import sys
    for n, tr in measure(float(sys.argv[1]) if len(sys.argv) > 1 else 20.0).items():
        print(f'{n:16} pid {tr.pid}: baseline {tr.baseline() / 1024:.1f} MiB, peak {tr.peak() / 1024:.1f} MiB, '
              f'end {tr.rss[-1] / 1024:.1f} MiB, VmHWM {tr.hwm_end / 1024:.1f} MiB ({len(tr.rss)} samples)')
