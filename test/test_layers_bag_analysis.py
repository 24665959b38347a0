"""bag/ and analysis/ import neither rclpy nor the nodes nor the benchmarks (DESIGN.md, layers 3 and 4)."""
import ast
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / 'antenna_es'
LAYERS = ('bag', 'analysis')
FORBIDDEN = ('rclpy', 'rcl_interfaces', 'antenna_es.nodes', 'antenna_es.bench')
#: Until plant_simulator and es_controller import StepTrace from antenna_es.nodes._trace (issue 14), this
#: re-export stays for them; delete it and this entry together.
TRANSITIONAL: set[str] = set()


def _sources(layer: str) -> list[Path]:
    return sorted(p for p in (PACKAGE / layer).glob('*.py') if f'{layer}/{p.name}' not in TRANSITIONAL)


def _imported(path: Path) -> list[str]:
    names = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            names += [node.module] + [f'{node.module}.{a.name}' for a in node.names]
    return names


def _forbidden(name: str) -> bool:
    return any(name == f or name.startswith(f + '.') for f in FORBIDDEN)


@pytest.mark.parametrize('layer', LAYERS)
def test_sources_import_no_rclpy_nodes_or_benchmarks(layer):
    offenders = [f'{p.name}: {n}' for p in _sources(layer) for n in _imported(p) if _forbidden(n)]
    assert not offenders, offenders
    assert not [p.name for p in _sources(layer) if 'bench' in p.stem], 'benchmark code belongs in antenna_es/bench'


def test_importing_every_bag_and_analysis_module_loads_no_rclpy_nor_nodes():
    modules = [f'antenna_es.{layer}.{p.stem}' for layer in LAYERS for p in _sources(layer) if p.stem != '__init__']
    code = (f'import sys, importlib\nfor m in {modules!r}:\n    importlib.import_module(m)\n'
            f'print(sorted({{m for m in sys.modules if any(m == f or m.startswith(f + ".") for f in {FORBIDDEN!r})}}))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, check=True, timeout=120)
    assert out.stdout.strip() == '[]', out.stdout
