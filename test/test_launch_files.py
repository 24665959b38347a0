"""launch/*.launch.py without ROS launch (no wheel of it here): they parse, expose
generate_launch_description, and, run against stand-ins of launch/launch_ros that record what they
are given, name executables this package installs and parameter files that exist and that the nodes
take.  The SIL graph is then started from those files, as ros2 launch would start it."""
from __future__ import annotations

import ast
import re
import runpy
import sys
import tempfile
import types
from pathlib import Path

import pytest
import yaml

from antenna_es.sil.launchfile import sil_params_files
from antenna_es.sil.params import node_param_names

ROOT = Path(__file__).resolve().parents[1]
LAUNCH = ROOT / 'launch'
FILES = ('sil.launch.py', 'gimbal.launch.py')


def console_scripts() -> set[str]:
    return set(re.findall(r"'(\w+)': 'antenna_es\.nodes\.\w+:main'", (ROOT / 'setup.py').read_text()))


class Recorded:
    """A launch action or event stand-in: keeps its arguments."""

    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


class LaunchConfiguration:
    def __init__(self, name):
        self.name = name

    def perform(self, context):
        return context[self.name]


@pytest.fixture
def stand_ins(monkeypatch, tmp_path):
    """launch, launch_ros and ament_index_python as modules of recording classes (share = the source tree);
    sil.launch.py's params files go to a temporary directory under ``tmp_path``."""
    monkeypatch.setattr(tempfile, 'tempdir', str(tmp_path))
    names = {
        'launch': {'LaunchDescription': type('LaunchDescription', (Recorded,), {})},
        'launch.actions': {n: type(n, (Recorded,), {}) for n in ('DeclareLaunchArgument', 'EmitEvent', 'LogInfo',
                                                                 'OpaqueFunction', 'RegisterEventHandler')},
        'launch.event_handlers': {'OnProcessExit': type('OnProcessExit', (Recorded,), {})},
        'launch.events': {'Shutdown': type('Shutdown', (Recorded,), {})},
        'launch.substitutions': {'LaunchConfiguration': LaunchConfiguration},
        'launch_ros': {}, 'launch_ros.actions': {'Node': type('Node', (Recorded,), {})},
        'ament_index_python': {}, 'ament_index_python.packages': {'get_package_share_directory': lambda pkg: str(ROOT)},
    }
    for name, attrs in names.items():
        module = types.ModuleType(name)
        module.__dict__.update(attrs)
        monkeypatch.setitem(sys.modules, name, module)


def launch(file: str, **args: str) -> list[Recorded]:
    """Run ``file``'s generate_launch_description and its OpaqueFunction with the declared defaults
    overridden by ``args``; every action it returns."""
    description = runpy.run_path(str(LAUNCH / file))['generate_launch_description']()
    entities = description.args[0]
    declared = {e.args[0]: e.kwargs['default_value'] for e in entities if type(e).__name__ == 'DeclareLaunchArgument'}
    assert set(args) <= set(declared), f'{file} declares {sorted(declared)}'
    context = {**declared, **args}
    out = []
    for e in entities:
        if type(e).__name__ == 'OpaqueFunction':
            out += e.kwargs['function'](context)
    return out


def nodes(actions: list[Recorded]) -> dict[str, Recorded]:
    return {a.kwargs['name']: a for a in actions if type(a).__name__ == 'Node'}


@pytest.mark.parametrize('file', FILES)
def test_parses_and_exposes_generate_launch_description(file):
    tree = ast.parse((LAUNCH / file).read_text(), filename=file)
    functions = {n.name: n for n in tree.body if isinstance(n, ast.FunctionDef)}
    assert 'generate_launch_description' in functions and not functions['generate_launch_description'].args.args


def test_setup_installs_every_launch_file():
    assert "('share/' + PACKAGE + '/launch', glob('launch/*.launch.py'))" in (ROOT / 'setup.py').read_text()
    assert {p.name for p in LAUNCH.glob('*.launch.py')} == set(FILES)


def test_sil_launch_starts_runs_graph_with_files_the_nodes_take(stand_ins, tmp_path):
    actions = launch('sil.launch.py', scenario='depoint', duration='5', out=str(tmp_path / 'bag'))
    graph = nodes(actions)
    assert set(graph) == {'plant_simulator', 'signal_source', 'es_controller', 'bag_recorder', 'scene_markers'}
    for name, node in graph.items():
        assert node.kwargs['package'] == 'antenna_es' and node.kwargs['executable'] in console_scripts()
        (path,) = node.kwargs['parameters']
        data = yaml.safe_load(Path(path).read_text())
        values = data[name]['ros__parameters']
        if name != 'bag_recorder':                       # every name one the node declares
            flat = {k for k, v in values.items() if not isinstance(v, dict)} | \
                   {f'{k}.{s}' for k, v in values.items() if isinstance(v, dict) for s in v}
            assert flat <= node_param_names(name), flat - node_param_names(name)
    plant = yaml.safe_load(Path(graph['plant_simulator'].kwargs['parameters'][0]).read_text())
    plant = plant['plant_simulator']['ros__parameters']
    assert plant['duration'] == 5.0 and plant['paused'] is False and plant['mode'] == 'lockstep'
    assert plant['initial_position'] == [0.96, 2.8]               # depoint's posture, not the paper's
    recorder = yaml.safe_load(Path(graph['bag_recorder'].kwargs['parameters'][0]).read_text())
    assert recorder['bag_recorder']['ros__parameters']['output'] == str((tmp_path / 'bag').resolve())
    # the launch ends when the plant has finished
    (handler,) = [a for a in actions if type(a).__name__ == 'RegisterEventHandler']
    assert handler.args[0].kwargs['target_action'] is graph['plant_simulator']
    assert set(nodes(launch('sil.launch.py', record='false'))) == {'plant_simulator', 'signal_source',
                                                                    'es_controller'}
    with pytest.raises(ValueError, match="record:='maybe' is not allowed; allowed: true, false"):
        launch('sil.launch.py', record='maybe')


def test_gimbal_launch_names_the_example_file_and_remaps_the_controllers_topics(stand_ins, tmp_path):
    law = tmp_path / 'law.yaml'
    law.write_text('es_controller:\n  ros__parameters:\n    k1: 0.001\n')
    (controller,) = nodes(launch('gimbal.launch.py', power_topic='/beacon/power_dbm', law_file=str(law))).values()
    assert controller.kwargs['executable'] == 'es_controller' and 'es_controller' in console_scripts()
    default, given = controller.kwargs['parameters']
    assert Path(default) == ROOT / 'config' / 'gimbal_example.yaml' and Path(given) == law
    assert set(yaml.safe_load(Path(default).read_text())['es_controller']['ros__parameters']) <= \
        node_param_names('es_controller')
    remaps = dict(controller.kwargs['remappings'])
    assert remaps['/received_power'] == '/beacon/power_dbm'
    assert remaps['/effort_controller/commands'] == '/effort_controller/commands'
    # the topics remapped are the ones es_controller uses
    source = (ROOT / 'antenna_es' / 'nodes' / 'es_controller.py').read_text()
    assert all(f"'{topic}'" in source for topic in remaps), remaps
    (only,) = nodes(launch('gimbal.launch.py')).values()
    assert only.kwargs['parameters'] == [str(ROOT / 'config' / 'gimbal_example.yaml')]


@pytest.mark.slow
def test_the_sil_files_run_the_graph_as_ros2_launch_would(graph, tmp_path):
    """The five nodes started from sil.launch.py's files, nothing else: the plant starts unpaused,
    runs its duration and ends; the recorder writes the bag, with the scene's markers."""
    bag = tmp_path / 'bag'
    files = sil_params_files(tmp_path / 'params', scenario='paper', duration=1.0, out=str(bag))
    for name, path in files.items():
        graph.add(name, ['--params-file', str(path)])
    graph.start()
    plant = graph.nodes['plant_simulator']
    plant.proc.wait(120)                         # it ends by itself at duration (startup_timeout bounds the wait)
    assert plant.poll() == 0, plant.output()[-3000:]
    codes = graph.stop()
    assert all(code == 0 for code in codes.values()), codes
    assert any(bag.glob('*.mcap')) and (bag / 'metadata.yaml').is_file()
    from antenna_es.bag.reader import BagReader
    with BagReader(bag) as reader:
        assert sum(1 for _ in reader.messages(['/antenna_es/markers'])) > 0
