#!/usr/bin/env python3
"""
The layout's figures (issue 11): lines per node file, modules, README, tests, suite time.

    python tools/house_figures.py                 # the working tree
    python tools/house_figures.py --at daf2ca1    # a commit (before issue 11's layout)
    python tools/house_figures.py --tests         # also count the tests (pytest --collect-only)
    python tools/house_figures.py --suite         # also run the whole suite and time it

Lines are ``wc -l`` lines.  Modules are the ``.py`` files (``__init__``
included) of each top-level package.  ``--at`` reads the files of that
commit from git; ``--tests`` and ``--suite`` need the working tree (and,
for ``--suite``, a sourced tools/env.sh).
"""
import argparse
import os
import subprocess
import sys
import time
from typing import Dict, List, Optional, Tuple

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
#: node (or command-line tool) -> where its file has lived, newest first
NODE_FILES = {
    'controller_node': ['sma_control/nodes/controller_node.py'],
    'demo': ['sma_loop/demo.py', 'sma_control/nodes/demo.py'],
    'excite_node': ['sma_control/nodes/excite_node.py'],
    'identify_cli': ['sma_control/nodes/identify_cli.py'],
    'reference_node': ['sma_control/nodes/reference_node.py'],
    'tune_cli': ['sma_loop/tune_cli.py'],
    'hardware_node': ['sma_hw/nodes/hardware_node.py'],
    'rig_node': ['sma_hw/nodes/rig_node.py'],
    'sim_plant_node': ['sma_hw/nodes/sim_plant_node.py'],
}
PACKAGES = ('sma_control', 'sma_hw', 'sma_loop')


class Tree:
    """Files of the working tree, or of one commit."""

    def __init__(self, commit: Optional[str]) -> None:
        self.commit = commit
        if commit is None:
            self.files = [os.path.relpath(os.path.join(d, f), REPO)
                          for top in PACKAGES + ('docs',)
                          for d, _, names in os.walk(os.path.join(REPO, top)) for f in names]
            self.files.append('README.md')
        else:
            self.files = self._git('ls-tree', '-r', '--name-only', commit).splitlines()

    def _git(self, *args: str) -> str:
        return subprocess.run(['git', '-C', REPO] + list(args), check=True,
                              capture_output=True, text=True).stdout

    def lines(self, path: str) -> Optional[int]:
        """Return the line count of ``path``, None if it does not exist."""
        if path not in self.files:
            return None
        if self.commit is None:
            with open(os.path.join(REPO, path), 'rb') as f:
                return f.read().count(b'\n')
        return self._git('show', f'{self.commit}:{path}').count('\n')


def figures(tree: Tree) -> Tuple[Dict[str, Tuple[str, int]], Dict[str, int], int, int]:
    """Return node lines (name -> (path, lines)), modules per package, README lines, docs."""
    nodes = {}
    for name, paths in NODE_FILES.items():
        for path in paths:
            n = tree.lines(path)
            if n is not None:
                nodes[name] = (path, n)
                break
    modules = {p: sum(1 for f in tree.files if f.startswith(p + '/') and f.endswith('.py'))
               for p in PACKAGES}
    docs = sum(1 for f in tree.files if f.startswith('docs/') and f.endswith('.md'))
    return nodes, modules, tree.lines('README.md') or 0, docs


def count_tests() -> str:
    """Return pytest's collection summary line for test/."""
    out = subprocess.run([sys.executable, '-m', 'pytest', '--collect-only', '-q', 'test/'],
                         cwd=REPO, capture_output=True, text=True).stdout
    summary = [line for line in out.splitlines() if 'collected' in line or 'tests' in line]
    return summary[-1] if summary else out.strip().splitlines()[-1]


def run_suite() -> Tuple[int, float, str]:
    """Run ``python -m pytest -q test/``; return its exit code, wall seconds, last line."""
    start = time.monotonic()
    res = subprocess.run([sys.executable, '-m', 'pytest', '-q', '-p', 'no:cacheprovider',
                          'test/'], cwd=REPO, capture_output=True, text=True)
    wall = time.monotonic() - start
    lines = res.stdout.strip().splitlines()
    return res.returncode, wall, lines[-1] if lines else ''


def main(argv: Optional[List[str]] = None) -> int:
    """Print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--at', default=None, help='a commit instead of the working tree')
    parser.add_argument('--tests', action='store_true', help='count the tests (working tree)')
    parser.add_argument('--suite', action='store_true',
                        help='run the whole suite and time it (working tree)')
    args = parser.parse_args(argv)
    if args.at and (args.tests or args.suite):
        parser.error('--tests and --suite count the working tree, not --at')
    tree = Tree(args.at)
    nodes, modules, readme, docs = figures(tree)
    print(f'tree: {args.at or "working tree"}')
    print('lines per node file:')
    for name, (path, n) in nodes.items():
        print(f'  {name:16s} {n:5d}  {path}')
    print(f'  total            {sum(n for _, n in nodes.values()):5d}')
    print('modules (.py files): ' + ', '.join(f'{p} {n}' for p, n in modules.items())
          + f'; sma_control + sma_hw {modules["sma_control"] + modules["sma_hw"]}'
          + f'; all {sum(modules.values())}')
    print(f'README.md: {readme} lines; docs/: {docs} pages')
    if args.tests:
        print(f'tests: {count_tests()}')
    if args.suite:
        before = os.getloadavg()[0]
        code, wall, last = run_suite()
        print(f'suite: {last} in {int(wall // 60)} min {wall % 60:.0f} s (exit {code}; '
              f'{os.cpu_count()} cores, load average {before:.1f} at the start, '
              f'{os.getloadavg()[0]:.1f} at the end)')
        return code
    return 0


if __name__ == '__main__':
    sys.exit(main())
