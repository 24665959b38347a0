"""``antenna-es param`` against a live es_controller (a real process in the graph's domain), and its
params-file helpers on their own."""
from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from antenna_es.commands._param_client import ParamError, absolute_name, domain_id
from antenna_es.commands.param import file_keys, file_parameters, nested, node_pattern
from antenna_es.launch import Graph
from antenna_es.nodes.es_controller import PARAMS

ANTENNA_ES = str(Path(sys.prefix) / 'bin' / 'antenna-es')
#: the longest wait for the node and each answer: an upper bound, each call ends once it is answered
WAIT = ['--timeout', '30']


def param(env: dict, *args: str) -> subprocess.CompletedProcess:
    """``antenna-es param ARGS`` as its own process (in ``env``'s ROS domain)."""
    return subprocess.run([ANTENNA_ES, 'param', *args], env=env, capture_output=True, text=True, timeout=120)


def one_error(stderr: str) -> str:
    errors = [line for line in stderr.splitlines() if line.startswith('error: ')]
    assert len(errors) == 1 and 'Traceback' not in stderr, stderr
    return errors[0]


class Cli:
    """``antenna-es param`` in the graph's domain, called in this process (``cli.main``: the command's
    code without a Python start and rclpy import per call), or as its own process with ``own=True``."""

    def __init__(self, graph, monkeypatch, capsys):
        self.domain, self.env, self.monkeypatch, self.capsys = graph.domain_id, graph.env, monkeypatch, capsys

    def __call__(self, *args: str, wait=WAIT, own=False) -> tuple[int, str, str]:
        if own:
            proc = param(self.env, *args, *wait)
            return proc.returncode, proc.stdout, proc.stderr
        from antenna_es.cli import main
        self.capsys.readouterr()
        self.monkeypatch.setenv('ROS_DOMAIN_ID', str(self.domain))
        rc = main(['param', *args, *wait])
        out, err = self.capsys.readouterr()
        return rc, out, err

    def ok(self, *args: str) -> str:
        rc, out, err = self(*args)
        assert rc == 0, err
        return out

    def refused(self, *args: str, wait=WAIT, own=False) -> str:
        """The one ``error:`` line of a call that must exit 2."""
        rc, out, err = self(*args, wait=wait, own=own)
        assert rc == 2, (out, err)
        return one_error(err)


@pytest.fixture
def controller(graph, monkeypatch, capsys):
    """es_controller answering samples only (idle without a plant); rate_hz set at start, read-only.
    With the graph's Fast DDS profile, as `antenna-es run` starts its nodes: rclpy's participants
    after the first in a process (the in-process calls) wait for a writer's heartbeat, 3 s by default."""
    graph.fast_dds = True
    graph.add('es_controller', ['-p', 'trigger:=sample', '-p', 'rate_hz:=250.0'])
    graph.start()
    return Cli(graph, monkeypatch, capsys)


# -- against a live controller ---------------------------------------------------------------

def test_list_and_get_show_the_running_nodes_values(controller):
    listed = controller.ok('list', 'es_controller').splitlines()
    assert all(line.startswith('  ') for line in listed)
    names = {line.strip() for line in listed}
    assert {p.name for p in PARAMS} | {'use_sim_time'} <= names
    typed = controller.ok('list', '/es_controller', '--param-type', '--filter', 'k1|joints|rate').splitlines()
    assert typed == ['  joints (type: string array)', '  k1 (type: double)', '  rate_hz (type: double)']
    assert controller.ok('get', 'es_controller', 'k1') == 'Double value is: 0.2\n'
    assert controller.ok('get', 'es_controller', 'rate_hz') == 'Double value is: 250.0\n'   # the node's, not a default
    assert controller.ok('get', 'es_controller', 'joints', '--hide-type') == "['tilt', 'azimuth']\n"
    assert "no parameter 'k3'" in controller.refused('get', 'es_controller', 'k3')


def test_a_missing_node_or_another_domain_is_a_clear_error(controller):
    with Graph() as other:                      # a domain nothing runs in
        proc = param(other.env, 'get', 'es_controller', 'k1', '--timeout', '1')
    assert proc.returncode == 2 and proc.stdout == ''
    line = one_error(proc.stderr)
    assert f"node '/es_controller' not found in ROS domain {other.domain_id} within 1 s" in line
    assert 'ROS_DOMAIN_ID' in line
    assert "'/no_such_node' not found" in controller.refused('list', 'no_such_node', wait=['--timeout', '1'])


def test_set_accepted_changes_the_value_and_refused_prints_the_reason(controller):
    assert controller.ok('set', 'es_controller', 'k1', '0.4') == 'Set parameter successful\n'
    assert controller.ok('get', 'es_controller', 'k1') == 'Double value is: 0.4\n'
    assert controller.ok('set', 'es_controller', 'max_torque', '[2.0, 3]') == 'Set parameter successful\n'
    assert controller.ok('get', 'es_controller', 'max_torque') == 'Double values are: [2.0, 3.0]\n'
    line = controller.refused('set', 'es_controller', 'k1', '-1', own=True)      # the command's own exit code
    assert line.startswith("error: Setting parameter failed: parameter 'k1'") and '>= 0' in line, line
    assert "'rate_hz' is read-only" in controller.refused('set', 'es_controller', 'rate_hz', '100')
    assert "no parameter 'k3'" in controller.refused('set', 'es_controller', 'k3', '1')
    assert controller.ok('get', 'es_controller', 'k1') == 'Double value is: 0.4\n'           # refusals changed nothing


def test_dump_loads_back_into_the_node_and_starts_a_new_one(graph, controller, tmp_path):
    controller.ok('set', 'es_controller', 'k1', '0.35')
    controller.ok('set', 'es_controller', 'max_torque', '[2.0, 3.0]')
    dump = tmp_path / 'dump.yaml'
    dump.write_text(controller.ok('dump', 'es_controller'))          # antenna-es param dump NODE > FILE
    data = yaml.safe_load(dump.read_text())
    values = data['/es_controller']['ros__parameters']
    assert values['k1'] == 0.35 and values['max_torque'] == [2.0, 3.0] and values['rate_hz'] == 250.0
    assert values['p_min'] == -math.inf and values['dither'] == 'sincos'
    controller.ok('set', 'es_controller', 'k1', '0.5')
    controller.ok('set', 'es_controller', 'max_torque', '[5.0, 5.0]')
    out = controller.ok('load', 'es_controller', str(dump))
    assert 'Set parameter k1 successful' in out and 'Set parameter rate_hz skipped: read-only' in out
    assert controller.ok('get', 'es_controller', 'k1') == 'Double value is: 0.35\n'
    assert controller.ok('get', 'es_controller', 'max_torque') == 'Double values are: [2.0, 3.0]\n'
    # a read-only value that differs is the node's to refuse
    values['rate_hz'] = 100.0
    changed = tmp_path / 'changed.yaml'
    changed.write_text(yaml.safe_dump(data))
    assert 'refused 1 of the' in controller.refused('load', 'es_controller', str(changed))
    # --params-file takes the dump at start: a new controller holds its values, read-only ones too
    graph.nodes['es_controller'].stop()
    graph.add('es_controller', ['--params-file', str(dump)], name='es_controller_from_dump').start()
    assert controller.ok('get', 'es_controller', 'rate_hz') == 'Double value is: 250.0\n'
    assert controller.ok('get', 'es_controller', 'k1') == 'Double value is: 0.35\n'


# -- the helpers, without ROS ----------------------------------------------------------------

def test_params_file_keys_follow_rcl_node_names_and_wildcards(tmp_path):
    entry = {'ros__parameters': {'k1': 1.0}}
    data = {'es_controller': entry, '/**': entry, '/other': entry, '/*/es_controller': entry}
    assert file_keys(data, tmp_path, '/es_controller', True) == ['/**', 'es_controller']
    assert file_keys(data, tmp_path, '/ns/es_controller', True) == ['/**', '/*/es_controller']
    assert file_keys(data, tmp_path, '/es_controller', False) == ['es_controller']
    assert node_pattern('/**').fullmatch('/a/b/c') and not node_pattern('/*/x').fullmatch('/x')
    with pytest.raises(ParamError, match=r"no parameters for /ns/es_controller: it has them for es_controller"):
        file_keys({'es_controller': entry}, tmp_path, '/ns/es_controller', True)
    with pytest.raises(ParamError, match='is not a ROS parameter file'):
        file_keys({'es_controller': {'k1': 1.0}}, tmp_path, '/es_controller', True)


def test_params_file_values_keep_their_yaml_types(tmp_path):
    from rcl_interfaces.msg import ParameterType as T
    data = yaml.safe_load("n:\n  ros__parameters:\n    max_torque: [.inf, .inf]\n    p_min: -.inf\n"
                          "    mixed: [1, 2.5]\n    label: '0.5'\n    power: {model: airy, noise_std: 0.1}\n")
    got = file_parameters(data, ['n'], tmp_path)
    assert got['max_torque'].value.type == T.PARAMETER_DOUBLE_ARRAY
    assert list(got['max_torque'].value.double_array_value) == [math.inf, math.inf]
    assert got['p_min'].value.type == T.PARAMETER_DOUBLE and got['p_min'].value.double_value == -math.inf
    assert list(got['mixed'].value.double_array_value) == [1.0, 2.5]
    assert got['label'].value.type == T.PARAMETER_STRING and got['label'].value.string_value == '0.5'
    assert got['power.model'].value.string_value == 'airy' and got['power.noise_std'].value.double_value == 0.1
    with pytest.raises(ParamError, match=r"parameter 'x' = None cannot be a ROS parameter"):
        file_parameters({'n': {'ros__parameters': {'x': None}}}, ['n'], tmp_path)


def test_names_nesting_and_domain_checks():
    assert nested({'power.model': 'airy', 'power.noise_std': 0.1, 'k1': 1.0}) == \
        {'power': {'model': 'airy', 'noise_std': 0.1}, 'k1': 1.0}
    assert absolute_name('es_controller') == '/es_controller' and absolute_name('/a/b') == '/a/b'
    with pytest.raises(ParamError, match="'es controller' is not a ROS node name"):
        absolute_name('es controller')
    assert domain_id({}) == 0 and domain_id({'ROS_DOMAIN_ID': '42'}) == 42
    for bad in ('abc', '-1', '300'):
        with pytest.raises(ParamError, match='allowed: a whole number 0-232'):
            domain_id({'ROS_DOMAIN_ID': bad})


@pytest.mark.parametrize('argv, needle', [
    (['param'], 'the following arguments are required: VERB'),
    (['param', 'get', 'es_controller'], 'the following arguments are required: PARAM'),
    (['param', 'get', 'es_controller', 'k1', '--timeout', '0'], "'0' must be > 0"),
    (['param', 'frob', 'es_controller'], "invalid choice: 'frob'"),
])
def test_bad_arguments_give_one_error_line_and_exit_2(argv, needle, capsys):
    from antenna_es.cli import main
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 2
    assert needle in one_error(capsys.readouterr().err)


def test_help_of_every_verb_has_examples(capsys):
    from antenna_es.cli import main
    for verb in ('list', 'get', 'set', 'describe', 'dump', 'load'):
        with pytest.raises(SystemExit) as exit_:
            main(['param', verb, '--help'])
        out = capsys.readouterr().out
        assert exit_.value.code == 0 and 'examples:' in out and 'antenna-es param set es_controller k1' in out
