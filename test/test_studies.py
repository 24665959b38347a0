"""Studies: chunked == unchunked, basin agrees with single runs, parts resume, CLI errors."""
import subprocess
import sys

import numpy as np
import pytest

from antenna_es.analysis.metrics import convergence_time
from antenna_es.core.loop import simulate
from antenna_es.core.scenario import load_scenario
from antenna_es.studies import TOL, BasinSpec, merge, run_part, run_study


@pytest.fixture(scope='module')
def small_basin(tmp_path_factory):
    out1 = tmp_path_factory.mktemp('one')
    out4 = tmp_path_factory.mktemp('four')
    one, four = BasinSpec(n=4, duration=25.0, chunks=1), BasinSpec(n=4, duration=25.0, chunks=4)
    run_study('basin', out1, basin=one, progress=lambda s: None)
    for i in range(4):                                    # as four independent jobs would
        run_study('basin', out4, basin=four, chunk=(i, 4), progress=lambda s: None)
    return one, merge('basin', out1, basin=one), four, merge('basin', out4, basin=four), out4


def test_chunked_and_unchunked_basin_give_the_same_result(small_basin):
    _, a, _, b, _ = small_basin
    np.testing.assert_array_equal(a['converged'], b['converged'])
    np.testing.assert_array_equal(a['t_converge'], b['t_converge'])        # NaN == NaN here too
    np.testing.assert_array_equal(a['final_error'], b['final_error'])


def test_basin_agrees_with_single_runs_at_sampled_points(small_basin):
    spec, merged, *_ = small_basin
    scn = load_scenario('paper')
    for k in (0, 5, 10, 15):
        res = simulate(scn, spec.grid()[k], duration=spec.duration, record_every=50)
        err = np.linalg.norm(res.error()[:, 0], axis=-1)
        tc = convergence_time(res.t, err, tol=TOL)
        if tc is None:
            assert not merged['converged'][k]
        else:
            assert merged['t_converge'][k] == pytest.approx(tc, abs=1e-9)
    assert 0 < merged['converged'].sum() < 16 or merged['converged'].all()


def test_existing_parts_are_not_recomputed(small_basin):
    *_, four, _, out4 = small_basin
    path = out4 / 'basin' / 'parts' / 'chunk_000_of_004.npz'
    stamp = path.stat().st_mtime_ns
    assert run_part('basin', 'chunk_000_of_004', out4, basin=four) == path
    assert path.stat().st_mtime_ns == stamp


def test_part_names_are_the_units_run_part_takes():
    from antenna_es.studies import part_names
    names = part_names('basin', BasinSpec(n=4, chunks=4))
    assert names == [f'chunk_{i:03d}_of_004' for i in range(4)]
    assert len(part_names('compare')) == 12                 # 4 controllers x 3 scenarios
    assert 'cernml_es__depoint' in part_names('compare')


def test_merge_names_missing_parts(tmp_path):
    from antenna_es.errors import ConfigError
    with pytest.raises(ConfigError, match='part\\(s\\) missing'):
        merge('basin', tmp_path, basin=BasinSpec(n=2, chunks=2))


@pytest.mark.parametrize('argv, needle', [
    (['study', 'basin', '--chunk', '5/4'], "must be I/N with 0 <= I < N"),
    (['study', 'orbit'], "invalid choice: 'orbit'"),
    (['study', 'all', '--chunk', '0/2'], '--chunk goes with one study'),
])
def test_study_bad_arguments(argv, needle, tmp_path):
    proc = subprocess.run([sys.executable, '-m', 'antenna_es.cli', *argv, '--out', str(tmp_path)],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and needle in proc.stderr and 'Traceback' not in proc.stderr


# --- latency ----------------------------------------------------------------
@pytest.fixture(scope='module')
def small_latency(tmp_path_factory):
    from antenna_es.study_latency import LatencySpec
    out = tmp_path_factory.mktemp('latency')
    spec = LatencySpec(epsilons=(0.01,), latencies=(0.0, 0.02), rates=(100.0,), duration=30.0)
    run_study('latency', out, latency=spec, progress=lambda s: None)
    return spec, out


def test_latency_study_maps_what_the_theory_predicts(small_latency):
    from antenna_es.study_report import latency_outputs
    spec, out = small_latency
    res = latency_outputs(out, spec)
    cells = {(r['kind'], r['latency_s'], r['receiver_rate_hz']): r for r in res['rows']}
    assert set(cells) == {('delay', 0.0, 0.0), ('delay', 0.02, 0.0), ('rate', 0.0, 100.0)}
    assert cells['delay', 0.0, 0.0]['near_converged'] and cells['delay', 0.0, 0.0]['pred_stable']
    assert not cells['delay', 0.02, 0.0]['near_converged'] and not cells['delay', 0.02, 0.0]['pred_stable']
    assert res['summary']['delay'] == {'cells': 2, 'agree': 2, 'disagree_at': [], 'near_converge': 1,
                                       'named_all_converge': res['summary']['delay']['named_all_converge']}
    assert res['figure'].stat().st_size > 10_000
    lines = res['csv'].read_text().splitlines()
    assert len(lines) == 4 and lines[0].startswith('kind,epsilon,latency_s')


def test_latency_study_resumes_from_its_parts(small_latency):
    from antenna_es.studies import part_names
    spec, out = small_latency
    names = part_names('latency', latency=spec)
    assert len(names) == 2 + 3
    stamps = {n: (out / 'latency' / 'parts' / f'{n}.npz').stat().st_mtime_ns for n in names}
    run_study('latency', out, latency=spec, progress=lambda s: None)
    assert {n: (out / 'latency' / 'parts' / f'{n}.npz').stat().st_mtime_ns for n in names} == stamps


@pytest.mark.parametrize('argv, needle', [
    (['study', 'latency', '--rates', '50,600'], 'above the 500 Hz control rate'),
    (['study', 'latency', '--epsilons', '0,0.01'], "--epsilons: '0' must be > 0"),
    (['study', 'latency', '--latencies-ms', '4,4'], 'must be distinct'),
    (['study', 'basin', '--epsilons', '0.01'], '--epsilons go(es) with `study latency`'),
])
def test_latency_study_bad_arguments(argv, needle, tmp_path):
    proc = subprocess.run([sys.executable, '-m', 'antenna_es.cli', *argv, '--out', str(tmp_path)],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and needle in proc.stderr and 'Traceback' not in proc.stderr
    assert sum(line.startswith('error:') for line in proc.stderr.splitlines()) == 1


def _leo_row(controller, loss):
    t = np.arange(len(loss)) * 0.02
    alpha = np.sqrt(np.asarray(loss) / 12.0) * 0.0254
    from antenna_es.analysis.tracking import tracking_summary
    return {'controller': controller, 'scenario': 'leo_tle', 'duration_s': float(t[-1]), 'along_track_s': 2.0,
            'torque_rms_Nm': [0.1, 0.2], **tracking_summary(t, alpha, np.asarray(loss), 0.0254),
            '_series': {'t': t, 'loss_db': np.asarray(loss, dtype=float), 'elevation': np.full(len(t), 0.5)}}


def test_leo_tle_report_from_parts(tmp_path):
    from antenna_es import study_report as rep
    from antenna_es.studies import _save
    parts = tmp_path / 'leo_tle' / 'parts'
    parts.mkdir(parents=True)
    rows = {'program': [0.5, 0.6, 0.7, 0.8], 'program_es': [0.5, 0.7, 0.01, 0.02], 'es': [0.5, 0.1, 0.3, 0.4]}
    for name, loss in rows.items():
        _save(parts / f'{name}.npz', _leo_row(name, loss))
    out = rep.leo_tle_outputs(tmp_path)
    assert out['figure'].is_file() and (tmp_path / 'leo_tle' / 'leo_tle.json').is_file()
    # below both others at samples 2 and 3 only (sample 0 ties, sample 1 is above ES alone)
    assert out['fraction_below_both'] == 0.5 and out['below_both_from_s'] == pytest.approx(0.04)
    # one block of 0.04 s (two samples) below, one not
    assert rep.below_both(rep.merge('leo_tle', tmp_path), block_s=0.04)['fraction_blocks_below_both'] == 0.5
    assert out['table'].count('\n') == 4 and 'program track + ES' in out['table']
    rows['program_es'][-1] = 0.9
    _save(parts / 'program_es.npz', _leo_row('program_es', rows['program_es']))
    assert rep.leo_tle_outputs(tmp_path)['below_both_from_s'] is None       # not below at the end
