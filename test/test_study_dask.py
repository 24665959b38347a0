"""Studies on Dask: the same results as serial, parts saved as they finish (a killed worker loses
none), progress and errors naming the part, simulate --grid in parts."""
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from antenna_es.studies import BasinSpec, GainsSpec, merge, part_names, run_study

distributed = pytest.importorskip('distributed')


@pytest.fixture(scope='module')
def client():
    """One single-worker LocalCluster for the module; a task whose worker dies fails at once
    (allowed-failures 0) instead of being retried, so a kill shows up as a failed part."""
    import dask

    from antenna_es.study_dask import local_cluster
    with dask.config.set({'distributed.scheduler.allowed-failures': 0}):
        with local_cluster(1) as cluster, distributed.Client(cluster) as c:
            yield c


def _wait_for(condition, what, timeout=120.0):
    """Poll ``condition`` until true; fail naming ``what`` after ``timeout`` s."""
    end = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > end:
            pytest.fail(f'timed out waiting for {what}')
        time.sleep(0.05)


def test_dask_study_gives_the_serial_result(client, tmp_path):
    basin = BasinSpec(n=4, duration=25.0, chunks=4)
    gains = GainsSpec(epsilons=(0.02,), ratios=(0.5, 1.0), duration=10.0)
    lines = []
    for study in ('basin', 'gains'):
        run_study(study, tmp_path / 'serial', basin, gains, progress=lambda s: None)
        run_study(study, tmp_path / 'dask', basin, gains, progress=lines.append, scheduler=client)
    a, b = merge('basin', tmp_path / 'serial', basin=basin), merge('basin', tmp_path / 'dask', basin=basin)
    for key in ('converged', 't_converge', 'final_error'):
        np.testing.assert_array_equal(a[key], b[key])                     # NaN == NaN too
    assert merge('gains', tmp_path / 'serial', gains=gains) == merge('gains', tmp_path / 'dask', gains=gains)
    # progress: parts done / total, each part once
    done = [line for line in lines if '/4 done: chunk_' in line]
    assert len(done) == 4 and any('4/4 done' in line for line in done)
    assert any('1 Dask worker(s) at tcp://' in line for line in lines)


def test_a_failing_part_is_named_and_the_others_are_saved(client, tmp_path):
    from antenna_es.study_dask import PartError, run_parts
    saved = {}
    with pytest.raises(PartError, match=r'part b failed: ZeroDivisionError: division by zero; the 2 finished'):
        run_parts(client, 'study x', ['a', 'b', 'c'], lambda n: n if n != 'b' else 1 / 0,
                  [('a',), ('b',), ('c',)], saved.__setitem__, lambda s: None)
    assert saved == {'a': 'a', 'c': 'c'}


def test_a_failing_part_is_named_in_serial_too(tmp_path, monkeypatch):
    from antenna_es import studies
    from antenna_es.study_dask import PartError

    def chunk(spec, i):
        if i == 1:
            raise FloatingPointError('overflow in the plant')
        return {'index': spec.chunk_indices(i)}
    monkeypatch.setattr(studies, 'basin_chunk', chunk)
    with pytest.raises(PartError, match=r'study basin: part chunk_001_of_002 failed: FloatingPointError: overflow'):
        run_study('basin', tmp_path, BasinSpec(n=2, chunks=2), progress=lambda s: None)
    assert [p.name for p in (tmp_path / 'basin' / 'parts').glob('*.npz')] == ['chunk_000_of_002.npz']


def test_a_killed_worker_loses_no_finished_part(client, tmp_path):
    """Kill the worker while `antenna-es study` runs on the cluster: the parts saved before stay as
    they were, the run names the lost part, and a rerun computes only the missing ones."""
    address = client.scheduler.address
    pids = client.run(os.getpid)
    names = part_names('basin', BasinSpec(n=4, chunks=4))
    parts = tmp_path / 'basin' / 'parts'
    argv = [sys.executable, '-m', 'antenna_es.cli', 'study', 'basin', '--grid', '4', '--chunks', '4',
            '--out', str(tmp_path), '--scheduler', address]
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _wait_for(lambda: any(parts.glob('*.npz')) or proc.poll() is not None, 'the first saved part')
        for pid in pids.values():
            os.kill(pid, signal.SIGKILL)
        before = {p.name: p.stat().st_mtime_ns for p in parts.glob('*.npz')}
        out, err = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 2, err
    assert 'error: study basin: part chunk_00' in err and 'its worker process died while running it' in err
    assert 'a rerun computes only the rest' in err and 'Traceback' not in err
    assert 1 <= len(before) < len(names)
    after = {p.name: p.stat().st_mtime_ns for p in parts.glob('*.npz')}
    assert {k: after[k] for k in before} == before                  # saved parts untouched
    client.wait_for_workers(1, timeout=120)                           # the nanny restarts the worker
    rerun = subprocess.run(argv, capture_output=True, text=True, timeout=300)
    assert rerun.returncode == 0, rerun.stderr
    missing = len(names) - len(after)
    assert f'{len(after)} cached, {missing} to run' in rerun.stderr
    assert sum(' done: chunk_' in line for line in rerun.stderr.splitlines()) == missing
    final = {p.name: p.stat().st_mtime_ns for p in parts.glob('*.npz')}
    assert len(final) == len(names) and {k: final[k] for k in after} == after


def test_simulate_batch_in_parts_matches_one_batch(client, monkeypatch):
    """Paper scenario (noise-free): parts of 3 on Dask == one batch; a noisy scenario's parts give
    the same result on Dask as serially (each part draws its own, seeded noise)."""
    from antenna_es import study_dask
    from antenna_es.core.loop import simulate
    from antenna_es.core.scenario import load_scenario
    monkeypatch.setattr(study_dask, 'BATCH_PART', 3)
    theta0 = np.random.default_rng(1).uniform(-np.pi, np.pi, (7, 2))
    scn = load_scenario('paper')
    one = simulate(scn, theta0, duration=2.0, record_every=10)
    parts = study_dask.simulate_batch(scn, theta0, 2.0, 10, client, lambda s: None)
    for field in ('t', 'theta', 'theta_dot', 'tau', 'power', 'source_theta'):
        np.testing.assert_array_equal(getattr(one, field), getattr(parts, field))
    noisy = load_scenario('ku_1m2')
    serial = study_dask.simulate_batch(noisy, theta0[:5] * 0.1 + 0.5, 1.0, 10, 'serial', lambda s: None)
    dask = study_dask.simulate_batch(noisy, theta0[:5] * 0.1 + 0.5, 1.0, 10, client, lambda s: None)
    np.testing.assert_array_equal(serial.theta, dask.theta)
    np.testing.assert_array_equal(serial.power, dask.power)


def test_simulate_grid_on_a_local_cluster(tmp_path):
    """The default scheduler of `simulate --grid` (a LocalCluster started and closed by the command)."""
    import json
    argv = [sys.executable, '-m', 'antenna_es.cli', 'simulate', '--grid', '3', '--duration', '2']
    runs = {}
    for sched in ('local', 'serial'):
        proc = subprocess.run(argv + ['--out', str(tmp_path / f'{sched}.json'), '--scheduler', sched],
                              capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, proc.stderr
        runs[sched] = json.loads((tmp_path / f'{sched}.json').read_text())['runs']
    assert runs['local'] == runs['serial'] and len(runs['local']) == 9


@pytest.mark.parametrize('argv, needle', [
    (['study', 'basin', '--scheduler', 'cluster1'],
     "--scheduler: 'cluster1' is not allowed; use serial, local or a Dask scheduler address"),
    (['study', 'basin', '--scheduler', 'tcp://host'], "'tcp://host' is not allowed"),
    (['simulate', '--posture', 'red', '--scheduler', 'serial'], '--scheduler goes with --grid'),
])
def test_scheduler_bad_arguments(argv, needle, tmp_path):
    proc = subprocess.run([sys.executable, '-m', 'antenna_es.cli', *argv], capture_output=True, text=True,
                          timeout=60, cwd=tmp_path)
    assert proc.returncode == 2 and needle in proc.stderr and 'Traceback' not in proc.stderr
