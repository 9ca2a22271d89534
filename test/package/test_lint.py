"""Lint as a test, in ament style: ament_flake8 (max line 99, single quotes) and pep257."""

import os

from ament_flake8.main import main_with_errors
from ament_pep257.main import main as pep257_main
import pytest

SOURCE = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
PATHS = [os.path.join(SOURCE, p)
         for p in ('dpend_ros', 'test', 'bench', 'examples', 'launch', 'docs', 'setup.py')]


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    rc, errors = main_with_errors(argv=PATHS)
    assert rc == 0, f'{len(errors)} flake8 error(s):\n' + '\n'.join(errors)


@pytest.mark.pep257
@pytest.mark.linter
def test_pep257():
    assert pep257_main(argv=PATHS) == 0, 'pep257 errors, see the output above'
