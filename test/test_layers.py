"""
The package's layers point one way, with no import cycle.

``sma_control`` (controller, identification, ROS plumbing) imports nothing
from ``sma_hw`` or ``sma_loop``; ``sma_hw`` (rig, drivers, simulated wire)
nothing from ``sma_loop``, and from ``sma_control`` only its core, its
identification and its ROS helpers (never a node); ``sma_loop`` composes
the two.  Every import counts, also one inside a function: a late import is
how a cycle hides.  The pure layers import no rclpy, not even through
another module, and the pure tests load without it.
"""
import ast
import importlib
import os
import subprocess
import sys
from typing import Dict, List, Set

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PACKAGES = ('sma_control', 'sma_hw', 'sma_loop')
#: package -> the packages it may import
ALLOWED = {'sma_control': {'sma_control'},
           'sma_hw': {'sma_control', 'sma_hw'},
           'sma_loop': {'sma_control', 'sma_hw', 'sma_loop'}}
#: the parts of sma_control that sma_hw may import (the simulated wire's characterisation
#: uses identification and the model, the emulator the parameter-file writer; nodes rosutil)
HW_FROM_CONTROL = ('sma_control.core', 'sma_control.ident', 'sma_control.rosutil')
PURE = ('sma_control.core', 'sma_control.ident', 'sma_control.metrics',
        'sma_control.trajectories', 'sma_control.report', 'sma_hw.plant', 'sma_hw.backends',
        'sma_hw.emulator', 'sma_hw.heating', 'sma_hw.rig_rules', 'sma_hw.safety',
        'sma_loop.engine', 'sma_loop.model_files')
#: test files that must load without rclpy (the pure engine and rig tests)
PURE_TESTS = ('test_engine', 'test_heating_watch', 'test_rig_rules', 'test_rig_safety',
              'test_run_bag')


def _modules() -> Dict[str, str]:
    found = {}
    for package in PACKAGES:
        for folder, _, files in os.walk(os.path.join(ROOT, package)):
            for name in files:
                if name.endswith('.py'):
                    path = os.path.join(folder, name)
                    module = os.path.relpath(path, ROOT)[:-3].replace(os.sep, '.')
                    found[module[:-len('.__init__')] if module.endswith('.__init__')
                          else module] = path
    return found


MODULES = _modules()


def _imports(module: str) -> Set[str]:
    """Return the package modules ``module`` imports, anywhere in its text."""
    with open(MODULES[module]) as f:
        tree = ast.parse(f.read())
    names: Set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
            names.update(f'{node.module}.{a.name}' for a in node.names)
    return {n for n in names if n in MODULES and n != module}


GRAPH = {m: _imports(m) for m in MODULES}


def test_the_package_tree_is_found():
    assert {'sma_control.core.controller', 'sma_hw.nodes.sim_plant_node',
            'sma_loop.lockstep'} <= set(MODULES)


@pytest.mark.parametrize('package', PACKAGES)
def test_a_package_imports_only_the_layers_below_it(package):
    wrong = sorted((m, i) for m in GRAPH if m.split('.')[0] == package
                   for i in GRAPH[m] if i.split('.')[0] not in ALLOWED[package])
    assert not wrong, wrong


def test_sma_hw_takes_from_sma_control_only_its_core_ident_and_rosutil():
    taken = sorted((m, i) for m in GRAPH if m.split('.')[0] == 'sma_hw'
                   for i in GRAPH[m] if i.split('.')[0] == 'sma_control')
    assert taken, 'sma_hw imports nothing of sma_control: the rule below says nothing'
    wrong = [(m, i) for m, i in taken
             if not any(i == p or i.startswith(p + '.') for p in HW_FROM_CONTROL)]
    assert not wrong, wrong


def test_no_import_cycle():
    # a package's __init__ importing its own submodules is no cycle of the code
    graph = {m: {i for i in deps if not m.startswith(i + '.')} for m, deps in GRAPH.items()}
    state: Dict[str, int] = {}
    cycles: List[List[str]] = []

    def visit(m: str, path: List[str]) -> None:
        state[m] = 1
        for n in sorted(graph[m]):
            if state.get(n) == 1:
                cycles.append(path[path.index(n):] + [n])
            elif n not in state:
                visit(n, path + [n])
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])
    assert not cycles, cycles


def test_the_pure_layers_import_no_rclpy():
    pure = sorted(m for m in MODULES if any(m == p or m.startswith(p + '.') for p in PURE))
    assert 'sma_control.core.controller' in pure and 'sma_hw.plant.wire' in pure
    code = ('import importlib, sys\n'
            f'for m in {pure!r}:\n'
            '    importlib.import_module(m)\n'
            "print(sorted(n for n in sys.modules\n"
            "             if n.split('.')[0] in ('rclpy', 'rcl_interfaces')))\n")
    out = subprocess.run([sys.executable, '-c', code], cwd=ROOT, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == '[]', out.stdout


def test_the_pure_tests_load_with_rclpy_unimportable():
    """A meta-path finder refuses rclpy: a pure test that needed ROS to load would fail here."""
    code = ('import importlib, importlib.abc, sys\n'
            'class NoRos(importlib.abc.MetaPathFinder):\n'
            '    def find_spec(self, name, path=None, target=None):\n'
            "        if name.split('.')[0] in ('rclpy', 'rcl_interfaces'):\n"
            "            raise ImportError('rclpy is blocked: ' + name)\n"
            'sys.meta_path.insert(0, NoRos())\n'
            "sys.path[:0] = ['.', 'test']\n"
            f'for m in {PURE_TESTS!r}:\n'
            '    importlib.import_module(m)\n'
            "print('loaded')\n")
    out = subprocess.run([sys.executable, '-c', code], cwd=ROOT, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == 'loaded'


PACKAGE_INITS = sorted(m for m, path in MODULES.items() if path.endswith('__init__.py'))


@pytest.mark.parametrize('package', PACKAGE_INITS)
def test_every_package_says_its_public_face(package):
    """``__all__`` names what the package offers: all its modules, or the names it exports."""
    module = importlib.import_module(package)
    offered = getattr(module, '__all__', None)
    assert offered, f'{package} has no __all__'
    children = (m.rsplit('.', 1) for m in MODULES if '.' in m)
    submodules = {name for parent, name in children
                  if parent == package and not name.startswith('_')}
    listed = set(offered) & submodules
    if listed:      # a list of modules: every module, and nothing else
        assert set(offered) == submodules, sorted(set(offered) ^ submodules)
    else:           # a list of names: each one is there
        missing = [n for n in offered if not hasattr(module, n)]
        assert not missing, missing
