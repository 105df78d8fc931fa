"""
The source trees the lint tests check.

The repository is the package, so colcon's ``build/`` and ``install/`` and the
virtual environment sit inside it: the linters get explicit paths instead of
``.``, or they would lint generated copies and third-party code.
"""
import os

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
LINT_PATHS = [os.path.join(ROOT, p) for p in ('sma_control', 'sma_hw', 'sma_loop', 'test', 'bench',
                                              'tools', 'launch', 'setup.py')
              if os.path.exists(os.path.join(ROOT, p))]
