"""Start-up benchmark: how long ``antenna-es run`` takes around the simulation itself.

Each repetition runs ``antenna-es run --duration 1`` as a user does (a fresh
process, a bag) and takes three figures from the outside and from the bag:

* command → first sample: from starting the command to the send time of the
  first ``/received_power`` sample (its publish time in the bag);
* last sample → exit: from the send time of the last sample to the command's
  exit (the nodes' stops, the bag's close, the summary);
* the command's whole wall time;
* the CPU seconds (user + sys) of the command and every process it waited
  for (its nodes, the fork server): the work of a run, which a busy machine
  stretches less than the wall times.

The baseline of the first figure, measured alongside, is one node process
importing its module (plant_simulator, the heaviest): the part of a start no
graph starter can remove (the fork server imports it once too).  Medians over
the repetitions.
"""
from __future__ import annotations

import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from antenna_es.bench import Row, benchmark, row

NAME = 'startup'
TOPIC = '/received_power'


def timed_run(out: Path, duration: float = 1.0, timeout: float = 120.0) -> dict[str, float]:
    """One ``antenna-es run --duration`` into ``out``: its wall figures, s."""
    from antenna_es.bag.reader import BagReader
    cmd = [sys.executable, '-m', 'antenna_es.cli', 'run', '--duration', f'{duration:g}', '--out', str(out)]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.time()
    t0 = time.monotonic()
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    wall = time.monotonic() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    ended = started + wall
    if res.returncode != 0:
        raise RuntimeError(f'{" ".join(cmd)} failed (exit {res.returncode}):\n{res.stderr[-3000:]}')
    with BagReader(out) as bag:
        sent = [m.publish_time for m in bag.messages([TOPIC])]
    return {'first_sample_s': min(sent) * 1e-9 - started, 'last_to_exit_s': ended - max(sent) * 1e-9,
            'wall_s': wall, 'cpu_s': cpu, 'samples': float(len(sent))}


def node_import_time() -> float:
    """Wall s for a fresh interpreter to import the plant node's module."""
    t0 = time.monotonic()
    subprocess.run([sys.executable, '-c', 'import antenna_es.nodes.plant_simulator'], check=True, timeout=60)
    return time.monotonic() - t0


@benchmark(NAME)
def bench_startup(quick: bool) -> list[Row]:
    """How long `antenna-es run --duration 1` takes to its first sample, after its last, and in all."""
    reps = 2 if quick else 5
    runs, imports = [], []
    with tempfile.TemporaryDirectory(prefix='antenna_es_bench_startup_') as tmp:
        for i in range(reps):                    # interleaved, so both see the same machine load
            imports.append(node_import_time())
            runs.append(timed_run(Path(tmp) / f'run{i}'))
    first = statistics.median(r['first_sample_s'] for r in runs)
    last = statistics.median(r['last_to_exit_s'] for r in runs)
    wall = statistics.median(r['wall_s'] for r in runs)
    cpu = statistics.median(r['cpu_s'] for r in runs)
    base = statistics.median(imports)
    return [
        row(NAME, f'antenna-es run: command to first sample (median of {reps})', first, 's', base,
            'one node process importing plant_simulator', '<= 1.5 s', first <= 1.5),
        row(NAME, f'antenna-es run: last sample to exit (median of {reps})', last, 's', None, '-',
            '<= 1 s', last <= 1.0),
        row(NAME, f'antenna-es run --duration 1: wall (median of {reps})', wall, 's', None, '-',
            '<= 4 s', wall <= 4.0),
        row(NAME, f'antenna-es run --duration 1: CPU s, command and nodes (median of {reps})', cpu, 's', None,
            '-', 'info', None),
    ]
