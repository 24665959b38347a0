"""Running a study's parts on Dask (issue 17): a LocalCluster, an existing cluster, or in-process.

``--scheduler serial`` runs the parts one after the other in this process; ``local`` starts a
:class:`distributed.LocalCluster` with one single-threaded worker process per core; an address
(``tcp://host:8786``) connects to a running scheduler.  Workers only compute a part's value;
this process saves each part as it arrives, so a killed worker loses at most the parts it was
running, and a cluster needs no shared file system (its workers need antenna_es installed).
"""
from __future__ import annotations

import contextlib
import os
import re
import time
from typing import Any, Callable, Iterator, Sequence

from antenna_es.errors import AntennaEsError, ConfigError

SCHEDULERS = ('serial', 'local')
_ADDRESS = re.compile(r'(tcp|tls|ws|wss|ucx)://[^\s:/]+:\d{1,5}')
CONNECT_TIMEOUT_S = 20.0
Progress = Callable[[str], None]


class PartError(AntennaEsError, RuntimeError):
    """One or more parts of a study failed; the message names them (finished parts are saved)."""


def check_scheduler(text: str) -> str:
    """``serial``, ``local`` or a scheduler address; ConfigError naming what is allowed otherwise."""
    if text in SCHEDULERS or _ADDRESS.fullmatch(text):
        return text
    raise ConfigError(f'--scheduler {text!r} is not allowed; use serial, local or a Dask scheduler '
                      f'address such as tcp://host:8786')


def local_cluster(n_workers: int | None = None):
    """A LocalCluster of ``n_workers`` (default: one per core) single-threaded worker processes.

    numba's kernel and BLAS keep to one thread per worker, so the workers do not fight over cores.
    """
    import logging

    from distributed import LocalCluster
    one = {k: '1' for k in ('NUMBA_NUM_THREADS', 'OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS')}
    # no dashboard; the scheduler's HTTP server (always started) on a free port, not a taken 8787
    return LocalCluster(n_workers=n_workers or os.cpu_count() or 1, threads_per_worker=1, processes=True,
                        dashboard_address=None, scheduler_kwargs={'dashboard': False, 'dashboard_address': ':0'},
                        silence_logs=logging.ERROR, env=one)


@contextlib.contextmanager
def client_for(scheduler) -> Iterator[Any]:
    """A Dask client for ``scheduler`` ('local', an address, or a Client, which is used as is);
    None for 'serial'.  A cluster started here is closed on the way out."""
    if scheduler is None or scheduler == 'serial':
        yield None
        return
    if not isinstance(scheduler, str):                       # a distributed.Client already
        yield scheduler
        return
    from distributed import Client
    check_scheduler(scheduler)
    if scheduler == 'local':
        with local_cluster() as cluster, Client(cluster) as client:
            yield client
        return
    try:
        client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError) as exc:
        raise ConfigError(f'--scheduler {scheduler}: no Dask scheduler answered ({exc})') from None
    with client:
        yield client


def describe(client) -> str:
    """'N Dask workers at ADDRESS' for the progress lines."""
    workers = client.scheduler_info().get('workers', {})
    return f'{len(workers)} Dask worker(s) at {client.scheduler.address}'


def run_parts(client, label: str, names: Sequence[str], compute: Callable[..., Any], args: Sequence[tuple],
              save: Callable[[str, Any], None], progress: Progress, total: int | None = None,
              cached: int = 0) -> None:
    """Compute ``compute(*args[k])`` for each part ``names[k]`` on ``client``'s workers (in order of
    priority) and ``save(name, value)`` each in this process as it completes.

    Progress: one line per finished part, ``[label] done/total name``.  Every part runs even if
    some fail; then PartError names the failed ones.
    """
    from distributed import as_completed
    total = len(names) + cached if total is None else total
    t0 = time.perf_counter()
    futures = {client.submit(compute, *a, key=f'{label}-{name}-{os.getpid()}-{time.time_ns()}',
                             priority=-k, pure=False): name
               for k, (name, a) in enumerate(zip(names, args))}
    failed: list[tuple[str, BaseException]] = []
    done = cached
    for future in as_completed(futures):
        name = futures[future]
        if future.status == 'finished':
            save(name, future.result())
            done += 1
            progress(f'[{label}] {done}/{total} done: {name} ({time.perf_counter() - t0:.0f} s elapsed)')
        else:
            exc = future.exception()
            failed.append((name, exc))
            progress(f'[{label}] FAILED: {name}: {_reason(exc)}')
    if failed:
        name, exc = failed[0]
        first = str(exc) if isinstance(exc, PartError) else f'{label}: part {name} failed: {_reason(exc)}'
        more = f' (and {len(failed) - 1} more: {", ".join(n for n, _ in failed[1:4])})' if len(failed) > 1 else ''
        raise PartError(f'{first}{more}; the {done} finished part(s) are saved, a rerun computes only the rest')


def _reason(exc: BaseException | None) -> str:
    if exc is None:
        return 'cancelled'
    if isinstance(exc, PartError):
        return str(exc)
    if type(exc).__name__ == 'KilledWorker':
        return 'its worker process died while running it'
    return f'{type(exc).__name__}: {exc}'


# --------------------------------------------------------------------------
# simulate --grid: one batch of postures as parts
# --------------------------------------------------------------------------
#: postures per part of ``simulate --grid``; fixed, so the parts (and each part's noise stream, drawn from
#: the scenario's seed) are the same whichever scheduler or cluster runs them
BATCH_PART = 500


def batch_slices(n: int, size: int | None = None) -> list[slice]:
    """Postures [0, n) in consecutive parts of at most ``size`` (default :data:`BATCH_PART`)."""
    size = size or BATCH_PART
    return [slice(i, min(i + size, n)) for i in range(0, n, size)]


def _simulate_part(scn, theta0, duration: float, record_every: int):
    from antenna_es.core.loop import simulate
    return simulate(scn, theta0, duration=duration, record_every=record_every)


def simulate_batch(scn, theta0, duration: float, record_every: int, scheduler, progress: Progress,
                   fraction: Callable[[float], None] | None = None):
    """``core.loop.simulate`` of a batch of postures, run as parts of :data:`BATCH_PART` on
    ``scheduler``; the parts' results joined along the batch axis (a LoopResult)."""
    import numpy as np

    from antenna_es.core.loop import LoopResult, simulate
    slices = batch_slices(len(theta0))
    results: dict[int, Any] = {}
    with client_for(scheduler) as client:
        if client is None:
            for k, sl in enumerate(slices):
                results[k] = simulate(scn, theta0[sl], duration=duration, record_every=record_every,
                                      progress=None if fraction is None else
                                      (lambda f, k=k: fraction((k + f) / len(slices))))
        else:
            progress(f'simulating {len(slices)} part(s) of at most {BATCH_PART} postures on {describe(client)}')
            names = [f'postures_{sl.start}-{sl.stop - 1}' for sl in slices]
            run_parts(client, 'simulate', names, _simulate_part,
                      [(scn, theta0[sl], duration, record_every) for sl in slices],
                      lambda name, res: results.__setitem__(names.index(name), res), progress)
    parts = [results[k] for k in range(len(slices))]
    first = parts[0]
    return LoopResult(first.t, *(np.concatenate([getattr(r, f) for r in parts], axis=1)
                                 for f in ('theta', 'theta_dot', 'tau', 'power')),
                      first.source_theta, first.steps)
