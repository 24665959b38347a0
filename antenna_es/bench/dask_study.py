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


def _study_wall(client, spec, root: Path, tag: str) -> float:
    from antenna_es.studies import run_study
    out = Path(tempfile.mkdtemp(prefix=f'{tag}_', dir=root))
    t0 = time.perf_counter()
    run_study('basin', out, basin=spec, progress=lambda s: None, scheduler=client)
    return time.perf_counter() - t0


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
    walls: dict[int, list[float]] = {1: [], 2: []}
    t0 = time.perf_counter()
    with local_cluster(1) as c1, local_cluster(2) as c2, Client(c1) as one, Client(c2) as two, \
            tempfile.TemporaryDirectory(prefix='bench_dask_') as tmp:
        startup = time.perf_counter() - t0
        for client in (one, two):
            client.run(_warm)
        for _ in range(rounds):                    # interleaved: a load change hits both alike
            walls[1].append(_study_wall(one, spec, Path(tmp), 'one'))
            walls[2].append(_study_wall(two, spec, Path(tmp), 'two'))
        n_trips = 50 if quick else 200
        two.submit(_noop, -1, pure=False).result()
        trips = []
        for i in range(n_trips):                   # one at a time: submit, run, result back
            t = time.perf_counter()
            two.submit(_noop, i, pure=False).result()
            trips.append(time.perf_counter() - t)
    load1 = os.getloadavg()[0]
    best1, best2 = min(walls[1]), min(walls[2])
    speedup = best1 / best2
    part_s = best1 / spec.chunks
    trip = statistics.median(trips)
    what = (f'basin {spec.n}x{spec.n}, {spec.chunks} parts of {spec.duration:g} s, best of {rounds} '
            f'interleaved; load avg {load0:.1f} → {load1:.1f}; all walls 1w {", ".join(f"{w:.1f}" for w in walls[1])}'
            f' s, 2w {", ".join(f"{w:.1f}" for w in walls[2])} s')
    return [row('dask basin study', f'speed-up, 2 vs 1 local worker ({what})', speedup, 'x', None, '',
                '>= 1.7', speedup >= 1.7),
            row('dask basin study', 'wall time on 2 local workers', best2, 's', best1, 'on 1 local worker',
                '-', None),
            row('dask task overhead', f'empty task round trip, median of {n_trips} (submit → result)', trip * 1e3,
                'ms', part_s * 1e3, 'one basin part on 1 worker', '-', None),
            row('dask cluster start-up', 'two LocalClusters (1 + 2 worker processes)', startup, 's', None, '',
                '-', None)]
