"""The package builds with colcon the way it would in a ROS workspace.

`ros2 run antenna_es <exe>` needs every executable under
install/antenna_es/lib/antenna_es/, the package.xml under share/antenna_es/
and the ament resource marker.  colcon-common-extensions comes from PyPI
(pinned in .ci/requirements.txt).
"""
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def console_scripts() -> list[str]:
    text = (ROOT / 'setup.py').read_text()
    names = re.findall(r"'(\w+)': 'antenna_es\.nodes\.\w+:main'", text)
    return names + ['antenna-es']


@pytest.fixture(scope='module')
def colcon_install(tmp_path_factory):
    colcon = Path(sys.prefix) / 'bin' / 'colcon'
    if not colcon.exists():
        pytest.fail(f'{colcon} missing: colcon-common-extensions is in .ci/requirements.txt')
    ws = tmp_path_factory.mktemp('ws')
    src = ws / 'src' / 'antenna_es'
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns('.venv', '.git', 'bags', 'out', '__pycache__',
                                                             '*.egg-info', 'build', 'install', 'log'))
    env = dict(os.environ, AMENT_PREFIX_PATH='', COLCON_HOME=str(ws / '.colcon'))
    proc = subprocess.run([str(colcon), 'build', '--base-paths', 'src'], cwd=ws, env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return ws / 'install'


def test_every_console_script_is_an_executable_under_lib_antenna_es(colcon_install):
    lib = colcon_install / 'antenna_es' / 'lib' / 'antenna_es'
    names = console_scripts()
    assert {'plant_simulator', 'signal_source', 'es_controller', 'bag_recorder', 'bag_player'} <= set(names)
    for name in names:
        exe = lib / name
        assert exe.is_file() and os.access(exe, os.X_OK), f'{exe} missing or not executable'


def test_share_has_package_xml_marker_and_config(colcon_install):
    share = colcon_install / 'antenna_es' / 'share'
    assert (share / 'antenna_es' / 'package.xml').is_file()
    assert (share / 'ament_index' / 'resource_index' / 'packages' / 'antenna_es').is_file()
    assert (share / 'antenna_es' / 'config' / 'scenarios' / 'paper.yaml').is_file()
    assert (share / 'antenna_es' / 'config' / 'foxglove' / 'antenna_es.json').is_file()     # the Foxglove layout


def test_package_xml_declares_the_runtime_dependencies():
    text = (ROOT / 'package.xml').read_text()
    assert '<build_type>ament_python</build_type>' in text and 'format="3"' in text
    for dep in ('rclpy', 'std_msgs', 'sensor_msgs', 'geometry_msgs', 'rosgraph_msgs', 'diagnostic_msgs',
                'std_srvs', 'python3-numpy', 'python3-scipy', 'python3-matplotlib'):
        assert f'<exec_depend>{dep}</exec_depend>' in text, dep


def test_setup_py_pulls_no_ros_wheel_and_requirements_are_pinned():
    setup = (ROOT / 'setup.py').read_text()
    requires = re.search(r"install_requires=\[([^\]]*)\]", setup).group(1)
    assert 'setuptools' in requires and not re.search(r'ros|rcl|msgs', requires), requires
    reqs = [line.split('#')[0].strip() for line in (ROOT / '.ci' / 'requirements.txt').read_text().splitlines()]
    reqs = [r for r in reqs if r]
    assert reqs and all('==' in r for r in reqs), reqs
    assert 'ros-jazzy-rclpy[fastrtps]==7.1.6' in reqs and 'ros-jazzy-common-interfaces==5.3.6' in reqs


def test_share_has_the_launch_files_and_the_files_they_name(colcon_install):
    share = colcon_install / 'antenna_es' / 'share' / 'antenna_es'
    launch = share / 'launch'
    assert sorted(p.name for p in launch.glob('*.launch.py')) == ['gimbal.launch.py', 'sil.launch.py']
    # gimbal.launch.py's default params file, sil.launch.py's default scenario
    assert (share / 'config' / 'gimbal_example.yaml').is_file()
    assert (share / 'config' / 'scenarios' / 'paper.yaml').is_file()
