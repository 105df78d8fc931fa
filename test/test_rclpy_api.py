"""
The package uses public rclpy API only, and the two facts it relies on hold.

Private rclpy names (its ``impl`` package, its pybind11 extension, an
underscore attribute of an rclpy object) can change in any rclpy release.  The first
test reads every Python file of the repository and names each use; the
private attribute names are those the installed rclpy's own objects carry,
so a new rclpy's new internals are covered too.  A class of ours that
derives from an rclpy class may not set or read one of them on ``self``
either: that would clobber or read rclpy's state.

What is relied on instead: rclpy raises its (unexported) ``RCLError`` from
``rclpy.init`` for bad ROS arguments, and it is a ``RuntimeError`` (the
runner turns it into ``invalid ROS arguments: …``).
"""
import ast
import os
import pathlib
from typing import Dict, List, Sequence, Set

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor
from rclpy.lifecycle import LifecycleNode
from rclpy.node import Node
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from sma_loop.lockstep import OrderedExecutor

REPO = pathlib.Path(__file__).resolve().parents[1]
SOURCES = ('sma_control', 'sma_hw', 'sma_loop', 'bench', 'tools', 'test', 'launch')
#: module paths that are private wherever they appear (split so this file does not match)
PRIVATE_MODULES = ('rclpy' + '.impl', '_rclpy' + '_pybind11', 'rclpy' + '_implementation')


def python_files() -> List[pathlib.Path]:
    files = []
    for top in SOURCES:
        for path in sorted((REPO / top).rglob('*.py')):
            if '__pycache__' not in path.parts:
                files.append(path)
    return files


def rclpy_private_names() -> Set[str]:
    """Underscore attributes of the installed rclpy's nodes, executors, entities, context."""
    context = Context()
    rclpy.init(context=context)
    try:
        node = LifecycleNode('rclpy_api_probe', context=context)
        objects = [node, SingleThreadedExecutor(context=context),
                   MultiThreadedExecutor(context=context), context,
                   node.create_publisher(Float64, 'rclpy_api_probe', 1),
                   node.create_subscription(Float64, 'rclpy_api_probe', lambda m: None, 1),
                   node.create_timer(1.0, lambda: None),
                   node.create_client(Trigger, 'rclpy_api_probe'),
                   node.create_service(Trigger, 'rclpy_api_probe_srv', lambda q, r: r),
                   node.get_clock()]
        names = set()
        for obj in objects:
            names |= {k for k in vars(obj) if k.startswith('_') and not k.startswith('__')}
            names |= {k for k in dir(type(obj)) if k.startswith('_') and not k.startswith('__')}
        node.destroy_node()
        return names
    finally:
        rclpy.shutdown(context=context)


def rclpy_derived_classes(trees: Dict[pathlib.Path, ast.Module]) -> Set[str]:
    """Names of our classes deriving (through ours, by name) from a class imported from rclpy."""
    rclpy_names = set()
    bases: Dict[str, List[str]] = {}
    for tree in trees.values():
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and (node.module or '').startswith('rclpy'):
                rclpy_names |= {a.asname or a.name for a in node.names}
            elif isinstance(node, ast.ClassDef):
                bases[node.name] = [b.id if isinstance(b, ast.Name) else
                                    b.attr if isinstance(b, ast.Attribute) else ''
                                    for b in node.bases]
    derived = set()
    changed = True
    while changed:
        changed = False
        for name, parents in bases.items():
            if name not in derived and any(p in rclpy_names or p in derived for p in parents):
                derived.add(name)
                changed = True
    return derived


def private_uses(extra: Sequence[pathlib.Path] = ()) -> List[str]:
    trees = {path: ast.parse(path.read_text(), str(path))
             for path in python_files() + list(extra)}
    private = rclpy_private_names()
    derived = rclpy_derived_classes(trees)
    found = []
    for path, tree in trees.items():
        where = os.path.relpath(path, REPO) if REPO in path.parents else path.name
        text = path.read_text()
        for module in PRIVATE_MODULES:
            if module in text:
                found.append(f'{where}: {module}')

        def visit(node: ast.AST, in_derived: bool) -> None:
            for child in ast.iter_child_nodes(node):
                inside = in_derived
                if isinstance(child, ast.ClassDef):
                    inside = child.name in derived
                if isinstance(child, ast.Attribute) and child.attr in private:
                    on_self = isinstance(child.value, ast.Name) and child.value.id == 'self'
                    if not on_self or inside:
                        found.append(f'{where}:{child.lineno}: .{child.attr}')
                visit(child, inside)
        visit(tree, False)
    return found


def test_no_private_rclpy_api_anywhere_in_the_repository():
    found = private_uses()
    assert not found, ('private rclpy API (breaks on an rclpy update; use the public API, '
                       'see docs/design.md):\n' + '\n'.join(found))


def test_the_check_sees_private_uses(tmp_path):
    probe = tmp_path / 'probe.py'
    probe.write_text('from rclpy.node import Node\n\n\n'
                     'def f(node):\n    return node._parameter_overrides\n\n\n'
                     'class Mine(Node):\n    def g(self):\n        self._clock = None\n\n\n'
                     'class Other:\n    def h(self):\n        self._clock = None\n')
    found = private_uses([probe])
    assert 'probe.py:5: ._parameter_overrides' in found
    assert 'probe.py:10: ._clock' in found          # would clobber rclpy's own attribute
    assert not [f for f in found if f.startswith('probe.py:14')]   # not an rclpy object


def test_rclpy_init_raises_a_runtime_error_for_bad_ros_arguments():
    context = Context()
    try:
        rclpy.init(args=['x', '--ros-args', '-p', 'poles'], context=context)
    except RuntimeError as exc:
        assert "Couldn't parse parameter override rule" in str(exc)
    else:
        pytest.fail('rclpy.init accepted a broken -p')
    finally:
        if context.ok():
            rclpy.shutdown(context=context)
    # anything else rclpy.init raised would escape sma_control.rosutil.runner.init_ros:
    # if this fails, this rclpy raises another type there; catch that type in init_ros


def test_ordered_executor_visits_nodes_in_the_order_added():
    context = Context()
    rclpy.init(context=context)
    try:
        nodes = [Node(f'order_{k}', context=context) for k in range(6)]
        executor = OrderedExecutor(context=context)
        for node in reversed(nodes):
            executor.add_node(node)
        assert executor.get_nodes() == list(reversed(nodes))
        executor.remove_node(nodes[2])
        assert executor.get_nodes() == [n for n in reversed(nodes) if n is not nodes[2]]
        executor.shutdown()
        for node in nodes:
            node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
