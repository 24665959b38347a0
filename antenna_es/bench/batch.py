"""``bench batch``: headless loop throughput, one batch of postures against one at a time."""
from __future__ import annotations

import time

import numpy as np

from antenna_es.bench import Row, benchmark, row


@benchmark('batch')
def bench_batch(quick: bool) -> list[Row]:
    """Headless loop throughput: 10 000 postures in one batch vs one at a time (same code)."""
    from antenna_es.core.loop import simulate
    from antenna_es.core.scenario import load_scenario
    scn = load_scenario('paper')
    n = 2000 if quick else 10000
    duration = 0.5 if quick else 2.0
    theta0 = np.random.default_rng(0).uniform(-np.pi, np.pi, (n, 2))
    simulate(scn, theta0[:1000], duration=0.01)           # compile / warm up both kernels
    simulate(scn, theta0[0], duration=0.01)
    best = 0.0
    for _ in range(2 if quick else 3):
        t0 = time.perf_counter()
        res = simulate(scn, theta0, duration=duration, record_every=10**9)
        best = max(best, res.steps * n / (time.perf_counter() - t0))
    single_n = 5 if quick else 20
    t0 = time.perf_counter()
    steps = 0
    for i in range(single_n):
        steps += simulate(scn, theta0[i], duration=duration, record_every=10**9).steps
    single = steps / (time.perf_counter() - t0)
    return [row('batch headless loop', f'trajectory-steps/s (RK4 paper model, {n} postures, closed loop)',
                best, 'steps/s', single, 'one trajectory at a time, same code', '>= 1e7', best >= 1e7)]
