"""``bench dask``: the basin study on 1 vs 2 local Dask workers, and an empty task's round trip."""
from __future__ import annotations

import os
import statistics
import tempfile
import time
from pathlib import Path

from antenna_es.bench import Row, benchmark, row


def _noop(i: int) -> int:
    return i


def _warm() -> None:
    """Load the compiled kernels in a worker, so the first timed part does not pay for it."""
    from antenna_es.studies import BasinSpec, basin_chunk
    basin_chunk(BasinSpec(n=2, duration=0.1, chunks=1), 0)


def _cpu_s() -> float:
    return time.process_time()


def _study_run(client, spec, root: Path, tag: str) -> tuple[float, float]:
    """(wall s, CPU s its workers got) of one basin study on ``client``'s workers."""
    from antenna_es.studies import run_study
    out = Path(tempfile.mkdtemp(prefix=f'{tag}_', dir=root))
    cpu0 = sum(client.run(_cpu_s).values())
    t0 = time.perf_counter()
    run_study('basin', out, basin=spec, progress=lambda s: None, scheduler=client)
    wall = time.perf_counter() - t0
    return wall, sum(client.run(_cpu_s).values()) - cpu0


@benchmark('dask', opt_in=True)
def bench_dask(quick: bool) -> list[Row]:
    """Basin study on 1 vs 2 local Dask workers (interleaved), and an empty task's round trip."""
    from distributed import Client

    from antenna_es.studies import BasinSpec
    from antenna_es.study_dask import local_cluster
    # every chunk is a 100 s closed loop of the paper scenario, as in the full study (n=100, 20 chunks)
    spec = BasinSpec(n=16, chunks=4, duration=50.0) if quick else BasinSpec(n=40, chunks=8, duration=100.0)
    rounds = 2 if quick else 3
    load0 = os.getloadavg()[0]
    runs: dict[int, list[tuple[float, float]]] = {1: [], 2: []}
    t0 = time.perf_counter()
    with local_cluster(1) as c1, local_cluster(2) as c2, Client(c1) as one, Client(c2) as two, \
            tempfile.TemporaryDirectory(prefix='bench_dask_') as tmp:
        startup = time.perf_counter() - t0
        for client in (one, two):
            client.run(_warm)
        for r in range(rounds):                    # interleaved, order alternating (ABBA): load drifts cancel
            for n, client in ((1, one), (2, two)) if r % 2 == 0 else ((2, two), (1, one)):
                runs[n].append(_study_run(client, spec, Path(tmp), f'w{n}'))
        n_trips = 50 if quick else 200
        two.submit(_noop, -1, pure=False).result()
        trips = []
        for i in range(n_trips):                   # one at a time: submit, run, result back
            t = time.perf_counter()
            two.submit(_noop, i, pure=False).result()
            trips.append(time.perf_counter() - t)
    load1 = os.getloadavg()[0]
    # speed-up: the median over rounds of (1-worker wall / 2-worker wall) of the same round; a best-of
    # over each alone pairs runs from different loads and can come out above 2 on 2 cores
    ratios = [a[0] / b[0] for a, b in zip(runs[1], runs[2])]
    speedup = statistics.median(ratios)
    wall1, wall2 = (statistics.median(w for w, _ in runs[n]) for n in (1, 2))
    cores2 = statistics.median(c / w for w, c in runs[2])   # cores the 2 workers got: CPU s / wall s
    cores1 = statistics.median(c / w for w, c in runs[1])
    part_s = wall1 / spec.chunks
    trip = statistics.median(trips)
    what = (f'basin {spec.n}x{spec.n}, {spec.chunks} parts of {spec.duration:g} s; median of {rounds} interleaved '
            f'rounds, per round {", ".join(f"{x:.2f}" for x in ratios)}; load avg {load0:.1f} → {load1:.1f}')
    return [row('dask basin study', f'speed-up, 2 vs 1 local worker ({what})', speedup, 'x', None, '',
                '>= 1.7', speedup >= 1.7),
            row('dask basin study', 'wall time on 2 local workers (median)', wall2, 's', wall1,
                'on 1 local worker (median)', '-', None),
            row('dask basin study', 'cores the 2 workers got (their CPU s / wall s, median)', cores2, 'cores',
                cores1, 'cores the 1 worker got', '2 on an idle 2-core machine', None),
            row('dask task overhead', f'empty task round trip, median of {n_trips} (submit → result)', trip * 1e3,
                'ms', part_s * 1e3, 'one basin part on 1 worker', '-', None),
            row('dask cluster start-up', 'two LocalClusters (1 + 2 worker processes)', startup, 's', None, '',
                '-', None)]
