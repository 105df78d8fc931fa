"""Style check of the whole package with ament_flake8."""
import os

import pytest
from ament_flake8.main import main_with_errors

from lint_paths import LINT_PATHS, ROOT

CONFIG = os.path.join(ROOT, 'test', 'flake8.ini')


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    rc, errors = main_with_errors(argv=['--config', CONFIG] + LINT_PATHS)
    assert rc == 0, 'Found %d code style errors / warnings:\n' % len(errors) + '\n'.join(errors)
