"""antenna-es tune: the choice of gains (core.tuning), its files and its refusals."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import yaml

from antenna_es.cli import main
from antenna_es.core import tuning
from antenna_es.core.loop import simulate
from antenna_es.core.plant import PlantParams
from antenna_es.core.power import detect, ideal_power
from antenna_es.core.scenario import load_scenario
from antenna_es.core.source import SourceParams

KU_RX = ['--set', 'receiver.rate_hz=100', '--set', 'receiver.latency_s=0.03', '--set', 'receiver.time_constant_s=0.01']


@pytest.fixture(scope='module')
def tuned(tmp_path_factory):
    """One tune of the shipped ku_receiver: (exit code, stdout, scenario file, params file)."""
    import contextlib
    import io
    out = tmp_path_factory.mktemp('tune')
    scn_file, params_file = out / 'ku_tuned.yaml', out / 'ku_tuned_es.yaml'
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(['tune', '--scenario', 'ku_receiver', '--max-converge', '20', '--quiet', '--out', str(scn_file),
                   '--params-out', str(params_file)])
    return rc, buf.getvalue(), scn_file, params_file


def _loss(scn, theta, direction):
    peak = detect(scn.power, ideal_power(scn.power, scn.source.angles_at(0.0), direction))
    return peak - detect(scn.power, ideal_power(scn.power, theta, direction))


def test_tune_on_ku_receiver_writes_a_scenario_that_converges_headless(tuned):
    rc, text, scn_file, _ = tuned
    assert rc == 0, text
    assert 'closed-loop check' in text and ': OK' in text
    scn = load_scenario(str(scn_file))
    shipped = load_scenario('ku_receiver')
    # the shipped scenario is tune's output: re-tuning it gives the same law
    assert (scn.es.k1, scn.es.k2, scn.es.epsilon, scn.es.p0) == (shipped.es.k1, shipped.es.k2, shipped.es.epsilon,
                                                                 shipped.es.p0)
    assert scn.name == 'ku_tuned' and scn.receiver == shipped.receiver and scn.source == shipped.source
    # a short batch from rest, source held: the 2 dB ring and the peak itself
    direction = scn.source.direction_at(0.0)
    still = replace(scn, source=SourceParams(motion='static', direction=tuple(direction)))
    star = np.asarray(scn.source.angles_at(0.0))
    d1 = scn.power.beamwidth * math.sqrt(2.0 / 12.0)
    d2 = d1 / math.sin(star[0])
    theta0 = star + np.array([[0, 0], [d1, 0], [-d1, 0], [0, d2], [0, -d2]])
    res = simulate(still, theta0, duration=25.0, record_every=10)
    assert np.all(_loss(scn, theta0, direction)[1:] > 1.9)          # each really starts 2 dB down
    late = res.t >= 20.0
    for b in range(len(theta0)):
        loss = _loss(scn, res.theta[late, b], direction)
        assert np.sqrt(np.mean(loss ** 2)) < 0.1, (b, loss.max())


def test_the_params_file_is_an_es_controller_parameter_file(tuned):
    from antenna_es.nodes.specs import ES_CONTROLLER
    rc, _, scn_file, params_file = tuned
    assert rc == 0
    data = yaml.safe_load(params_file.read_text())
    assert list(data) == ['es_controller'] and list(data['es_controller']) == ['ros__parameters']
    params = data['es_controller']['ros__parameters']
    specs = {p.name: p for p in ES_CONTROLLER}
    for name, value in params.items():
        assert name in specs, name
        assert specs[name].check(value) is None, (name, value)
    scn = load_scenario(str(scn_file))
    assert (params['k1'], params['k2'], params['epsilon'], params['p0'], params['dither'], params['rate_hz']) == \
        (scn.es.k1, scn.es.k2, scn.es.epsilon, scn.es.p0, scn.es.dither, scn.rate_hz)
    assert params['power_units'] == 'dB'
    # the controller's delay check: the chain's predicted limit in ε, a margin above the scenario's receiver
    seen = scn.receiver.latency_s + 0.5 / scn.receiver.report_rate(scn.rate_hz)
    assert seen / scn.es.epsilon < params['max_delay_over_epsilon'] < 10.0


def test_the_params_file_loads_into_es_controller(tuned, graph, probe):
    from test_nodes_common import get_params
    _, _, _, params_file = tuned
    params = yaml.safe_load(params_file.read_text())['es_controller']['ros__parameters']
    node = graph.add('es_controller', ['--params-file', str(params_file)])
    graph.start()
    got = get_params(probe, '/es_controller', list(params))
    for name, value in params.items():
        assert got[name] == pytest.approx(value) if not isinstance(value, str) else got[name] == value, name
    assert node.stop() == 0
    assert 'ignoring unknown parameter' not in node.output()


def test_an_impossible_request_exits_2_and_says_why(tmp_path, capsys):
    out = tmp_path / 'never.yaml'
    rc = main(['tune', '--scenario', 'ku_1m2', '--set', 'receiver.rate_hz=5', '--set', 'receiver.latency_s=0.5',
               '--max-converge', '10', '--quiet', '--out', str(out)])
    text = capsys.readouterr().out
    assert rc == 2
    assert 'no tuning meets the limits' in text and 'converge' in text
    assert 'effective delay' in text                     # the receiver's part of the why
    assert not out.exists()


@pytest.mark.parametrize('argv, words', [
    (['--max-converge', '-1'], '-1'),
    (['--scenario', 'no_such_scenario'], 'no_such_scenario'),
    (['--set', 'receiver.latency_s=-1'], 'receiver.latency_s'),
    (['--out', 'tuned.txt'], '.yaml'),
    (['--max-torque', '1', '2', '3'], '--max-torque'),
    (['--set', 'plant.damping=[0.1, 0.0]'], 'damping'),
])
def test_bad_input_is_one_error_line_and_exit_2(argv, words, capsys):
    try:
        rc = main(['tune', '--quiet', *argv])
    except SystemExit as exc:                 # argparse's own errors
        rc = exc.code
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.startswith('error:')]
    assert rc == 2 and len(lines) == 1 and words in lines[0], err
    assert 'Traceback' not in err


def test_help_has_examples(capsys):
    with pytest.raises(SystemExit) as exc:
        main(['tune', '--help'])
    text = capsys.readouterr().out
    assert exc.value.code == 0
    assert 'examples:' in text and 'antenna-es tune --scenario' in text and '--params-out' in text


def test_gimbal_example_carries_a_shipped_tuning_that_its_limits_do_not_shape():
    """config/gimbal_example.yaml has ku_receiver's law (tune's), and its torque and rate limits leave the
    law alone through a 2 dB re-peak (with the depoint law, max_torque_rate shaped most ticks)."""
    from pathlib import Path

    from antenna_es.sil.params import law_parameters
    example = Path(__file__).resolve().parents[1] / 'config' / 'gimbal_example.yaml'
    prm = yaml.safe_load(example.read_text())['es_controller']['ros__parameters']
    scn = load_scenario('ku_receiver')
    law = law_parameters(scn)
    for name in ('k1', 'k2', 'epsilon', 'p0', 'dither', 'rate_hz'):
        assert prm[name] == law[name], name
    res = simulate(scn, duration=35.0)                  # through the +θ1 step at 25 s
    tau = res.tau[:, 0]
    rate = np.abs(np.diff(tau, axis=0)) * prm['rate_hz']
    assert np.mean(np.any(rate > np.asarray(prm['max_torque_rate']), axis=1)) < 0.01
    assert np.all(np.abs(tau) < np.asarray(prm['max_torque']))


def test_two_params_files_the_tuned_one_last(tuned, graph, probe):
    """docs/gimbal.md: gimbal_example.yaml for the hardware settings, tune's file for the law."""
    from pathlib import Path

    from test_nodes_common import get_params
    _, _, _, params_file = tuned
    example = Path(__file__).resolve().parents[1] / 'config' / 'gimbal_example.yaml'
    law = yaml.safe_load(params_file.read_text())['es_controller']['ros__parameters']
    node = graph.add('es_controller', ['--params-file', str(example), '--params-file', str(params_file)])
    graph.start()
    got = get_params(probe, '/es_controller', ['k1', 'epsilon', 'start_enabled', 'trigger', 'max_torque'])
    assert got['k1'] == law['k1'] and got['epsilon'] == law['epsilon']
    assert got['start_enabled'] is False and got['trigger'] == 'timer'
    assert 'max_torque' not in law                              # tuned without a limit: the example's stays
    assert list(got['max_torque']) == yaml.safe_load(example.read_text())['es_controller']['ros__parameters'][
        'max_torque']
    assert node.stop() == 0


# --- core.tuning ----------------------------------------------------------------------------------------
def test_operating_point_of_a_dish_has_the_pattern_curvature_and_the_gimbal_inertia():
    scn = load_scenario('ku_1m2')
    op = tuning.operating_point(scn)
    bw, th1 = scn.power.beamwidth, scn.source.angles_at(0.0)[0]
    np.testing.assert_allclose(np.diag(op.hessian), [24 / bw ** 2, 24 * math.sin(th1) ** 2 / bw ** 2], rtol=1e-3)
    ix, iy, iz = scn.plant.inertia
    r = math.sin(th1) ** 2 / ix + math.cos(th1) ** 2 / iz      # the paper model's θ2 response (docs/averaging.md)
    np.testing.assert_allclose(op.mass, [iy, 1 / r], rtol=1e-6)
    np.testing.assert_allclose(op.damping, scn.plant.damping, rtol=1e-6)
    assert op.h_star == pytest.approx(scn.es.p0 - scn.power.peak_dbm, abs=1e-3) and not op.p0_chosen


def test_p0_is_raised_only_where_the_scenario_leaves_too_little_margin():
    low = tuning.operating_point(load_scenario('ku_1m2', {'controller.p0': -59.5}))
    assert low.p0_chosen and low.h_star >= tuning.H0_DB
    high = tuning.operating_point(load_scenario('ku_1m2', {'controller.p0': -50.0}))
    assert not high.p0_chosen and high.p0 == -50.0


@pytest.mark.parametrize('model', ['paper', 'rigid'])
def test_the_gains_give_the_damping_ratios_asked_for(model):
    scn = load_scenario('ku_1m2', {'plant.model': model})
    op = tuning.operating_point(scn)
    cost = tuning.cost_function(scn, op.direction, op.p0)
    for zeta in [(0.7, 0.7), (0.5, 1.5)]:
        k1, k2 = tuning._gains(scn, op, cost, zeta)
        es = replace(scn.es, k1=k1, k2=k2, p0=op.p0)
        stiff = np.diag(tuning.stiffness(scn.plant, es, cost, op.theta_star, 1e-3 * scn.power.beamwidth))
        got = op.damping / (2 * np.sqrt(stiff * op.mass))
        np.testing.assert_allclose(got, zeta, rtol=5e-3)          # (k rounded to 3 digits)


def test_an_undamped_gimbal_has_no_tuning():
    scn = load_scenario('ku_1m2')
    scn = replace(scn, plant=PlantParams(inertia=scn.plant.inertia, damping=(0.1, 0.0)))
    with pytest.raises(tuning.NoTuning, match='damping'):
        tuning.tune(scn, tuning.Limits())
