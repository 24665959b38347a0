"""The core never imports rclpy (DESIGN.md, layer 1)."""
import ast
import subprocess
import sys
from pathlib import Path

CORE = Path(__file__).resolve().parents[1] / 'antenna_es' / 'core'


def test_core_sources_do_not_import_rclpy():
    offenders = []
    for path in CORE.glob('*.py'):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            offenders += [f'{path.name}: {n}' for n in names if n.split('.')[0] in ('rclpy', 'rcl_interfaces')]
    assert not offenders, offenders


def test_importing_core_loads_no_rclpy():
    code = ('import sys, antenna_es.core.loop, antenna_es.core.averaged, antenna_es.core.scenario; '
            'print(any(m.split(".")[0] == "rclpy" for m in sys.modules))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == 'False'
